"""What the API takes and says about sign-offs (the reports themselves are files)."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from iiw.server.models import Signoff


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
