"""Moving reviews between findings without losing any history: carrying a review over to the finding of a newer
run that found the same defect, and retiring findings a live session merged away.

The review history (ReviewEvent) is append-only, in the database as well (migrations 0005, 0007, 0011): nothing
here updates or deletes an event. A carried review is new events on the receiving finding, the first naming where
it came from; a merged finding that holds a history is archived with it instead of deleted.
"""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from iiw.server.models import Finding, FindingDetection, ReviewEvent, utcnow
from iiw.server.reviews.service import REVIEW_FIELDS, status_of

CARRIED = "carried_over"
NOT_FOUND_AGAIN = "not_found_again"


def is_reviewed(finding: Finding) -> bool:
    return any(getattr(finding, name) is not None for name in REVIEW_FIELDS)


def carry_review(session: Session, *, source: Finding, target: Finding, actor: str) -> None:
    """Give `target` the disposition, severity and notes of `source` (a finding of an earlier run), recorded as
    target's review events: one 'carried_over' event ("carried over from F12 of run 1"), then one per field that
    changes, status included. The caller flushes and commits."""
    now = utcnow()
    events = [(CARRIED, None, f"carried over from F{source.id} of run {source.run.number}")]
    before = {name: getattr(target, name) for name in (*REVIEW_FIELDS, "status")}
    for name in REVIEW_FIELDS:
        setattr(target, name, getattr(source, name))
    target.status = status_of(target.disposition)
    events += [(name, before[name], getattr(target, name)) for name in before if getattr(target, name) != before[name]]
    session.add_all(
        ReviewEvent(finding_id=target.id, actor=actor, field=field, before=old, after=new, at=now)
        for field, old, new in events
    )
    target.updated_at = now


def mark_not_found_again(session: Session, *, finding: Finding, run_number: int, actor: str) -> None:
    """Keep `finding` listed in run `run_number`, which did not find it again, recording that in its history."""
    finding.not_found_again_in = run_number
    session.add(
        ReviewEvent(
            finding_id=finding.id,
            actor=actor,
            field=NOT_FOUND_AGAIN,
            before=None,
            after=f"not found again by run {run_number}; kept in its list with this review",
            at=utcnow(),
        )
    )


def retire_merged_findings(session: Session, finding_ids: Sequence[int]) -> None:
    """Remove the findings a live session merged into others: each loses its links to detections; one with a
    review history is archived (Finding.archived_at, listed nowhere, history kept), one without is deleted."""
    if not finding_ids:
        return
    with_history = set(
        session.scalars(select(ReviewEvent.finding_id).where(ReviewEvent.finding_id.in_(finding_ids)).distinct())
    )
    session.execute(delete(FindingDetection).where(FindingDetection.finding_id.in_(finding_ids)))
    for finding in session.scalars(select(Finding).where(Finding.id.in_(with_history))):
        finding.archived_at = utcnow()
    plain = [finding_id for finding_id in finding_ids if finding_id not in with_history]
    if plain:
        session.execute(delete(Finding).where(Finding.id.in_(plain)), execution_options={"synchronize_session": False})
    session.flush()
