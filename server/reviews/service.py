"""Reviewing findings: dispositions, severity and notes, with optimistic versioning and an append-only history.

`update_review` is the one way a review changes; the API, the browser and the concurrency tests all go through it.
"""

from __future__ import annotations

from collections.abc import Mapping

from sqlalchemy import event, select
from sqlalchemy.orm import Session
from sqlalchemy.orm.exc import StaleDataError

from iiw.server.errors import BadInput, Conflict, NotFound
from iiw.server.models import UNREVIEWED, Finding, ReviewEvent, utcnow

# disposition -> (label, the finding status it implies). Status drives the marker colours and the report.
DISPOSITIONS: dict[str, tuple[str, str]] = {
    "confirmed_crack": ("Confirmed crack", "confirmed"),
    "scratch": ("Scratch", "cosmetic"),
    "paint_crack_or_chip": ("Paint crack or chip", "cosmetic"),
    "dent": ("Dent", "defect"),
    "corrosion": ("Corrosion", "defect"),
    "false_alarm": ("False alarm", "dismissed"),
    "needs_ndi": ("Needs NDI follow-up (eddy current)", "follow-up"),
}
STATUSES = (UNREVIEWED, "confirmed", "follow-up", "defect", "cosmetic", "dismissed")
SEVERITIES = ("minor", "major", "critical")
REVIEW_FIELDS = ("disposition", "severity", "notes")
MAX_NOTES = 4000


def status_of(disposition: str | None) -> str:
    return UNREVIEWED if disposition is None else DISPOSITIONS[disposition][1]


def _validated(changes: Mapping[str, str | None]) -> dict[str, str | None]:
    unknown = set(changes) - set(REVIEW_FIELDS)
    if unknown:
        raise BadInput(f"cannot review {', '.join(sorted(unknown))}: a review sets {', '.join(REVIEW_FIELDS)}")
    clean: dict[str, str | None] = {}
    for name, value in changes.items():
        if value is not None and not isinstance(value, str):
            raise BadInput(f"{name} must be text or null")
        if name == "notes":
            value = (value or "").strip() or None
            if value is not None and len(value) > MAX_NOTES:
                raise BadInput(f"notes are limited to {MAX_NOTES} characters, these have {len(value)}")
        elif name == "disposition" and value is not None and value not in DISPOSITIONS:
            raise BadInput(f"no disposition {value!r} (dispositions: {', '.join(DISPOSITIONS)})")
        elif name == "severity" and value is not None and value not in SEVERITIES:
            raise BadInput(f"no severity {value!r} (severities: {', '.join(SEVERITIES)})")
        clean[name] = value
    return clean


def update_review(
    session: Session, *, finding_id: int, expected_version: int, actor: str, changes: Mapping[str, str | None]
) -> Finding:
    """Apply `changes` (any of disposition, severity, notes; None clears one) to the finding as `actor`, who last
    saw it at `expected_version`.

    Every field that really changes gets one ReviewEvent (who, when, before, after), as does the status that
    follows the disposition; the finding's version goes up by one. Raises NotFound, BadInput, or Conflict when the
    finding changed since `expected_version` (also when a concurrent writer commits first: the versioned UPDATE
    matches no row); nothing is written then. The caller commits (server.db.transaction)."""
    clean = _validated(changes)
    finding = session.get(Finding, finding_id)
    if finding is None:
        raise NotFound(f"no finding with id {finding_id}")
    if finding.version != expected_version:
        raise Conflict(_stale_message(session, finding, expected_version))
    before = {name: getattr(finding, name) for name in (*REVIEW_FIELDS, "status")}
    for name, value in clean.items():
        setattr(finding, name, value)
    finding.status = status_of(finding.disposition)
    now = utcnow()
    changed = [name for name in (*REVIEW_FIELDS, "status") if getattr(finding, name) != before[name]]
    for name in changed:
        session.add(
            ReviewEvent(
                finding_id=finding.id,
                actor=actor,
                field=name,
                before=before[name],
                after=getattr(finding, name),
                at=now,
            )
        )
    if changed:
        finding.updated_at = now
    try:
        session.flush()
    except StaleDataError:
        raise Conflict(
            f"finding F{finding_id} was changed by someone else while you saved version "
            f"{expected_version}; reload it and apply your change again (nothing was saved)"
        ) from None
    return finding


def _stale_message(session: Session, finding: Finding, expected_version: int) -> str:
    last = session.scalars(
        select(ReviewEvent).where(ReviewEvent.finding_id == finding.id).order_by(ReviewEvent.id.desc()).limit(1)
    ).first()
    by = f" (last by {last.actor} at {last.at:%Y-%m-%d %H:%M:%S} UTC: {last.field} -> {last.after})" if last else ""
    return (
        f"finding F{finding.id} changed since you loaded it: it is at version {finding.version}{by}, "
        f"you edited version {expected_version}; reload it and apply your change again (nothing was saved)"
    )


def review_history(session: Session, *, finding_id: int) -> list[ReviewEvent]:
    """Every review change of a finding, oldest first."""
    if session.get(Finding, finding_id) is None:
        raise NotFound(f"no finding with id {finding_id}")
    query = select(ReviewEvent).where(ReviewEvent.finding_id == finding_id).order_by(ReviewEvent.id)
    return list(session.scalars(query))


def reviewers(session: Session, *, flight_id: int) -> list[str]:
    """Who reviewed a flight's findings, in the order they first did."""
    query = (
        select(ReviewEvent.actor, ReviewEvent.id)
        .join(Finding, Finding.id == ReviewEvent.finding_id)
        .where(Finding.flight_id == flight_id)
        .order_by(ReviewEvent.id)
    )
    return list(dict.fromkeys(actor for actor, _ in session.execute(query)))


@event.listens_for(ReviewEvent, "before_update")
def _refuse_rewriting_history(_mapper, _connection, target: ReviewEvent) -> None:
    # The database refuses it too (trigger in migration 0005); this names the mistake before it gets there.
    raise BadInput(f"review event {target.id} cannot change: the review history is append-only")
