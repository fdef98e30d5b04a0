"""What an inspector's worklist says about each flight: how much of its review is left, its sign-off, and when it
was recorded (the recording's own clock where that is a calendar time)."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Literal

from sqlalchemy import select
from sqlalchemy.orm import Session

from iiw.server.findings.service import list_findings
from iiw.server.models import Flight, Frame, Signoff, utcnow
from iiw.server.reports.signoff import signoff_status

# A first frame's timestamp is a Unix time when it falls between 2000-01-01 and tomorrow; anything else is a
# device's own clock (seconds since it started, a rosbag's sim time...) and says nothing about the date.
EARLIEST_UNIX_TIME = datetime(2000, 1, 1, tzinfo=UTC).timestamp()
SignoffState = Literal["not signed off", "signed off", "changed since sign-off"]


@dataclass(frozen=True)
class ReviewCounts:
    """Over the findings the flight reports (those its findings list shows)."""

    findings: int
    unreviewed: int  # no disposition yet
    follow_up: int  # status follow-up: needs NDI
    critical: int  # severity critical


@dataclass(frozen=True)
class SignoffSummary:
    state: SignoffState
    signed_by: str | None
    at: datetime | None


def review_counts(session: Session, *, flight: Flight) -> ReviewCounts:
    findings = list_findings(session, flight_id=flight.id, sort="id") if flight.status != "ingesting" else []
    return ReviewCounts(
        findings=len(findings),
        unreviewed=sum(f.disposition is None for f in findings),
        follow_up=sum(f.status == "follow-up" for f in findings),
        critical=sum(f.severity == "critical" for f in findings),
    )


def signoff_summary(session: Session, *, flight: Flight) -> SignoffSummary:
    """The latest sign-off and whether the reviews changed since (an old sign-off that kept no state stands)."""
    last = session.scalar(select(Signoff).where(Signoff.flight_id == flight.id).order_by(Signoff.id.desc()).limit(1))
    if last is None:
        return SignoffSummary(state="not signed off", signed_by=None, at=None)
    changed = signoff_status(session, flight=flight, signoff=last)["changed"]
    return SignoffSummary(
        state="changed since sign-off" if changed else "signed off", signed_by=last.signed_by, at=last.at
    )


def recorded_at(session: Session, *, flight: Flight) -> tuple[datetime, Literal["recording", "ingest"]]:
    """When the flight was recorded: its first frame's timestamp when that is a Unix time, else its ingest."""
    first = session.scalar(select(Frame.timestamp).where(Frame.flight_id == flight.id).order_by(Frame.index).limit(1))
    latest = (utcnow() + timedelta(days=1)).timestamp()
    if first is not None and EARLIEST_UNIX_TIME <= first <= latest:
        return datetime.fromtimestamp(first, UTC), "recording"
    return flight.created_at, "ingest"
