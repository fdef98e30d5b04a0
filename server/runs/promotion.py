"""Promoting a run: making a complete candidate run the one a flight reports, with its reviews carried over.

A flight reports one run (Flight.reported_run; run 1, the ingest, at first). A run started later is a candidate:
what the flight reports changes only when a lead promotes it (the API's promote route needs the lead role; the
CLI is the local operator). The findings of the old reported list (its run's and those it kept as not found again)
are matched to the new run's by class, position within the flight's fusion gate and crack-line shape, one-to-one,
nearest first (server.runs.compare.match_by_position). A matched finding's review carries over to its new finding;
an unmatched one stays in the new list as not found again, with its review. Every carry-over and every "not found
again" is an event in the finding's review history, in the name of the lead who promoted.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from sqlalchemy.orm import Session

from iiw.server.errors import BadInput, Conflict
from iiw.server.findings.service import list_findings
from iiw.server.models import Finding, Flight, ProcessingRun
from iiw.server.reviews.carry import carry_review, is_reviewed, mark_not_found_again
from iiw.server.runs.compare import match_by_position
from iiw.server.runs.service import get_run

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Promotion:
    run: ProcessingRun
    previous: int = 0  # the run number reported before
    carried: int = 0  # reviews carried over to the new run's findings
    not_found_again: int = 0  # findings of the old list the new run did not find again


def promote_run(session: Session, *, flight: Flight, number: int, actor: str) -> Promotion:
    """Make run `number` (complete) the flight's reported run as `actor` (a lead, or the local operator).
    BadInput when it is already reported, Conflict while it is not complete. The caller commits."""
    run = get_run(session, flight_id=flight.id, number=number)
    if run.number == flight.reported_run:
        raise BadInput(f"run {number} of flight {flight.name!r} is already the reported run")
    if run.status != "complete":
        raise Conflict(f"run {number} of flight {flight.name!r} is {run.status}; only a complete run can be promoted")
    previous = flight.reported_run
    listed = list_findings(session, flight_id=flight.id, sort="id", include_weak=True)
    found = list_findings(session, flight_id=flight.id, run=number, sort="id", include_weak=True)
    pairs = match_by_position(listed, found, gate_m=flight.fusion_gate_m)
    carried = 0
    for pair in pairs:
        if is_reviewed(pair.base):
            carry_review(session, source=pair.base, target=pair.other, actor=actor)
            carried += 1
    matched = {pair.base.id for pair in pairs}
    lost: list[Finding] = [finding for finding in listed if finding.id not in matched]
    for finding in lost:
        mark_not_found_again(session, finding=finding, run_number=number, actor=actor)
    flight.reported_run = number
    session.flush()
    _log.info(
        "%s promoted run %d of flight %d (was run %d): %d reviews carried over, %d findings not found again",
        actor,
        number,
        flight.id,
        previous,
        carried,
        len(lost),
    )
    return Promotion(run=run, previous=previous, carried=carried, not_found_again=len(lost))
