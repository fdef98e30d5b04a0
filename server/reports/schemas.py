"""What the API takes and says about sign-offs (the reports themselves are files)."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, ConfigDict, Field

from iiw.server.models import Signoff


class SignoffIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    statement: str = Field("Signed off.", max_length=2000)


class SignoffOut(BaseModel):
    signed_by: str
    statement: str
    at: datetime

    @classmethod
    def of(cls, signoff: Signoff) -> SignoffOut:
        return cls(signed_by=signoff.signed_by, statement=signoff.statement, at=signoff.at)
