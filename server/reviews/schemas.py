"""What the API takes and says about reviews."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from iiw.server.models import ReviewEvent

Disposition = Literal[
    "confirmed_crack", "scratch", "paint_crack_or_chip", "dent", "corrosion", "false_alarm", "needs_ndi"
]
Severity = Literal["minor", "major", "critical"]


class ReviewIn(BaseModel):
    """The fields to change (leave a field out to keep it; null clears it) and the version they were made on."""

    model_config = ConfigDict(extra="forbid")

    version: int = Field(ge=1, description="The finding's version when it was loaded; a stale one gets 409.")
    disposition: Disposition | None = None
    severity: Severity | None = None
    notes: str | None = Field(None, max_length=4000)

    def changes(self) -> dict[str, str | None]:
        return {
            name: getattr(self, name) for name in ("disposition", "severity", "notes") if name in self.model_fields_set
        }


class ReviewEventOut(BaseModel):
    id: int
    actor: str
    field: str
    before: str | None
    after: str | None
    at: datetime

    @classmethod
    def of(cls, event: ReviewEvent) -> ReviewEventOut:
        return cls(
            id=event.id, actor=event.actor, field=event.field, before=event.before, after=event.after, at=event.at
        )


class DispositionOut(BaseModel):
    name: str
    label: str
    status: str


class VocabularyOut(BaseModel):
    dispositions: list[DispositionOut]
    severities: list[str]
    statuses: list[str]
