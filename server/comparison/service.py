"""Across inspections: flights of one structure share its world frame, so a finding is the same crack as an earlier
flight's finding when their positions agree within a gate; the growth in length is the difference."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from iiw.server.findings.service import list_findings
from iiw.server.models import Flight

DEFAULT_GATE_M = 0.03


@dataclass(frozen=True)
class Match:
    """A finding of this flight and, unless it is new, the nearest earlier finding within the gate."""

    finding_id: int
    length_mm: float | None
    earlier_flight: str | None = None
    earlier_finding_id: int | None = None
    earlier_length_mm: float | None = None
    distance_mm: float | None = None

    @property
    def new(self) -> bool:
        return self.earlier_finding_id is None

    @property
    def growth_mm(self) -> float | None:
        if self.length_mm is None or self.earlier_length_mm is None:
            return None
        return self.length_mm - self.earlier_length_mm


def earlier_flights(session: Session, *, flight: Flight) -> list[Flight]:
    """Complete flights of the same structure recorded before `flight`, latest first."""
    query = (
        select(Flight)
        .where(
            Flight.structure_id == flight.structure_id,
            Flight.id != flight.id,
            Flight.status == "complete",
            Flight.created_at <= flight.created_at,
        )
        .order_by(Flight.created_at.desc(), Flight.id.desc())
    )
    return list(session.scalars(query))


def compare_with_earlier(
    session: Session, *, flight: Flight, gate_m: float = DEFAULT_GATE_M
) -> tuple[list[Flight], list[Match]]:
    """Each finding of `flight` matched to the latest earlier flight that has a finding within `gate_m` metres."""
    earlier = earlier_flights(session, flight=flight)
    # Weak-evidence findings too: a crack seen faintly last time is not new when it is clear this time.
    candidates = [(f, list_findings(session, flight_id=f.id, include_weak=True)) for f in earlier]
    matches = []
    for finding in list_findings(session, flight_id=flight.id, sort="id", include_weak=True):
        here = np.array([finding.x, finding.y, finding.z])
        match = Match(finding.id, finding.length_mm)
        for other_flight, others in candidates:
            if not others:
                continue
            distances = np.linalg.norm(np.array([[o.x, o.y, o.z] for o in others]) - here, axis=1)
            nearest = int(np.argmin(distances))
            if distances[nearest] <= gate_m:
                other = others[nearest]
                match = Match(
                    finding.id,
                    finding.length_mm,
                    other_flight.name,
                    other.id,
                    other.length_mm,
                    float(distances[nearest] * 1000.0),
                )
                break
        matches.append(match)
    return earlier, matches
