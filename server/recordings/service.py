"""Duplicate-ingest detection: a recording whose content fingerprint matches a stored flight's is reported."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from iiw.server.errors import Conflict
from iiw.server.models import Flight


def check_duplicate(session: Session, fingerprint: str, *, path: str) -> None:
    """Conflict naming the flight already ingested from a recording with this fingerprint, if any."""
    existing = session.scalars(
        select(Flight).where(Flight.source_fingerprint == fingerprint, Flight.status != "failed").order_by(Flight.id)
    ).first()
    if existing is not None:
        raise Conflict(
            f"{path}: this recording was already ingested as flight {existing.id} ({existing.name!r}); "
            "pass --allow-duplicate to ingest it again"
        )
