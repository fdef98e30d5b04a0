"""What the API takes and says about sign-offs, the report's header and structure frame, and its completeness (the
reports themselves are files)."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from iiw.server.models import Signoff
from iiw.server.reports.metadata import ReportMetadata
from iiw.server.structures.frame import StructureFrame


class SignoffIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    statement: str = Field("Signed off.", max_length=2000)


class SignoffOut(BaseModel):
    signed_by: str
    statement: str
    at: datetime
    run: int | None = Field(description="The run signed off (null: signed before sign-offs named it).")
    signed_state: str | None = Field(description="SHA-256 of the run and its findings' reviews when signed.")
    current_state: str = Field(description="The same hash over the flight's reported run and reviews now.")
    changed: bool | None = Field(
        description="Changed since sign-off: a review or a promotion since (null: the sign-off recorded no state)."
    )

    @classmethod
    def of(cls, signoff: Signoff, status: dict[str, Any]) -> SignoffOut:
        """`status`: server.reports.signoff.signoff_status of it."""
        return cls(signed_by=signoff.signed_by, statement=signoff.statement, at=signoff.at, **status)


class StructureFrameOut(BaseModel):
    defined: bool = Field(
        description="Whether the flight has a structure frame; without one the report uses its world."
    )
    frame: StructureFrame | None
    units: list[str] = Field(description="The units an axis may take (count: numbered every pitch_mm).")


class HeaderField(BaseModel):
    name: str
    label: str
    description: str
    max_length: int | None
    choices: dict[str, str] | None = Field(description="A choice's values and their labels; null for free text.")


class HeaderForm(BaseModel):
    fields: list[HeaderField] = Field(description="The header's fields in the report's order.")
    values: ReportMetadata


class Completeness(BaseModel):
    complete: bool
    missing: list[str] = Field(description="What the report lacks, one line each; empty when complete.")
    unreviewed: list[int] = Field(description="The ids of the reported findings with no disposition.")
    draft: bool = Field(description="Whether the report is a draft: not signed off in its current state.")
