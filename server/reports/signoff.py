"""What a sign-off signs: the flight's reported run and the review state of every finding it reports.

The state is a SHA-256 over the run number and each reported finding's id, disposition, severity and notes (in id
order), and the report's header and structure frame once they are entered. A sign-off keeps the run and the state it
signed; any later change (a review, a promotion, an edited header or frame) makes the current state differ, and the
API and the report say "changed since sign-off" instead of presenting the new state as signed.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

from sqlalchemy.orm import Session

from iiw.server.errors import Conflict
from iiw.server.findings.service import list_findings
from iiw.server.models import Finding, Flight, Signoff


def review_state(flight: Flight, findings: list[Finding]) -> str:
    """The hex SHA-256 of the reported run's number, its findings' (id, disposition, severity, notes) and the
    flight's report header and structure frame (each only once entered, so a flight without them hashes as before
    they existed)."""
    rows = [[f.id, f.disposition, f.severity, f.notes] for f in sorted(findings, key=lambda f: f.id)]
    state: dict[str, Any] = {"run": flight.reported_run, "findings": rows}
    if flight.report_metadata is not None:
        state["header"] = flight.report_metadata
    if flight.structure_frame is not None:
        state["frame"] = flight.structure_frame
    text = json.dumps(state, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode()).hexdigest()


def current_state(session: Session, *, flight: Flight) -> str:
    return review_state(flight, list_findings(session, flight_id=flight.id, sort="id"))


def signable_state(session: Session, *, flight: Flight) -> str:
    """The state a sign-off now would sign; Conflict naming how many reported findings still lack a disposition."""
    findings = list_findings(session, flight_id=flight.id, sort="id")
    unreviewed = sum(1 for f in findings if f.disposition is None)
    if unreviewed:
        raise Conflict(
            f"{unreviewed} of the {len(findings)} reported findings of flight {flight.name!r} have no disposition "
            "yet; every reported finding needs one before the inspection can be signed off"
        )
    return review_state(flight, findings)


def signoff_status(session: Session, *, flight: Flight, signoff: Signoff) -> dict[str, Any]:
    """{run, signed_state, current_state, changed}: changed is None for a sign-off that recorded no state."""
    now = current_state(session, flight=flight)
    changed = None if signoff.signed_state is None else (signoff.signed_state != now)
    return {"run": signoff.run_number, "signed_state": signoff.signed_state, "current_state": now, "changed": changed}
