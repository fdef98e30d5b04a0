"""Across inspections: flights of one structure share its world frame, so a finding of a later flight is an earlier
flight's finding found again when the two match as two runs' findings do (server.runs.compare.match_by_position:
same kind, positions and crack lines within the gate, one-to-one, nearest first). The gate is the later flight's
localization (fusion) gate unless the caller names another.

A comparison is with one earlier flight (the latest before, unless the caller picks another) and has a row per
earlier finding, found again or not, and one per finding new since. Every finding of both flights takes part in the
matching, weak ones too (a crack seen faintly last time is not new when it is clear this time), but a row is shown
only where one of its findings is in its flight's list (reported, or reviewed): a weak false alarm that came and
went is nobody's row. A found-again crack's growth is its change in length, with the 1-sigma of that difference
from both lengths' own (the spread of each one's views); it is significant only beyond two sigma.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from sqlalchemy import select
from sqlalchemy.orm import Session

from iiw.server.errors import BadInput
from iiw.server.findings.service import list_findings
from iiw.server.models import Finding, Flight
from iiw.server.runs.compare import match_by_position

Change = Literal["found again", "not found again", "new since"]
# Growth counts as significant beyond this many standard deviations of the difference of the two lengths.
SIGNIFICANT_SIGMAS = 2.0


@dataclass(frozen=True)
class Growth:
    """A crack's change in length between two inspections, mm, and the 1-sigma of that change (None when either
    length's uncertainty is unknown, e.g. a length from a single view)."""

    mm: float
    sigma_mm: float | None

    @property
    def significant(self) -> bool:
        return self.sigma_mm is not None and self.mm > SIGNIFICANT_SIGMAS * self.sigma_mm


def growth_between(earlier: Finding, later: Finding) -> Growth | None:
    """later's length minus earlier's, sigma sqrt(s1^2 + s2^2); None unless both lengths are known."""
    if earlier.length_mm is None or later.length_mm is None:
        return None
    s1, s2 = earlier.length_sigma_mm, later.length_sigma_mm
    sigma = None if s1 is None or s2 is None else math.hypot(s1, s2)
    return Growth(later.length_mm - earlier.length_mm, sigma)


@dataclass(frozen=True)
class ComparisonRow:
    """An earlier finding and the later flight's finding of the same crack; either side None: not found again
    (no later one) or new since (no earlier one). distance_m: between the two positions."""

    earlier: Finding | None
    later: Finding | None
    distance_m: float | None = None

    @property
    def change(self) -> Change:
        if self.later is None:
            return "not found again"
        return "new since" if self.earlier is None else "found again"

    @property
    def growth(self) -> Growth | None:
        return None if self.earlier is None or self.later is None else growth_between(self.earlier, self.later)


@dataclass(frozen=True)
class FlightComparison:
    """`flight` against `earlier` (None when the structure has no earlier flight, and then no rows);
    candidates: every earlier flight of the structure, latest first. Rows: the earlier flight's findings in id order
    (found again or not), then the new ones in id order."""

    flight: Flight
    earlier: Flight | None
    candidates: list[Flight]
    gate_m: float
    rows: list[ComparisonRow]

    def count(self, change: Change) -> int:
        return sum(row.change == change for row in self.rows)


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


def compare_flights(
    session: Session, *, flight: Flight, earlier_id: int | None = None, gate_m: float | None = None
) -> FlightComparison:
    """`flight`'s findings against those of its structure's earlier flight `earlier_id` (default: the latest);
    gate_m: the matching distance in metres (default: `flight`'s fusion gate). BadInput when `earlier_id` is no
    earlier flight of the structure or the gate is not positive."""
    gate = flight.fusion_gate_m if gate_m is None else gate_m
    if gate <= 0:
        raise BadInput(f"the matching gate must be positive, not {gate} m")
    candidates = earlier_flights(session, flight=flight)
    if earlier_id is None:
        earlier = candidates[0] if candidates else None
    else:
        earlier = next((f for f in candidates if f.id == earlier_id), None)
        if earlier is None:
            raise BadInput(
                f"flight {earlier_id} is not an earlier complete flight of flight {flight.name!r}'s structure"
            )
    if earlier is None:
        return FlightComparison(flight, None, candidates, gate, [])
    before, listed_before = _findings(session, earlier)
    after, listed_after = _findings(session, flight)
    pairs = {pair.base.id: pair for pair in match_by_position(before, after, gate_m=gate)}
    rows = []
    for finding in before:
        pair = pairs.get(finding.id)
        if pair is None:
            if finding.id in listed_before:
                rows.append(ComparisonRow(finding, None))
        elif finding.id in listed_before or pair.other.id in listed_after:
            rows.append(ComparisonRow(finding, pair.other, pair.distance_m))
    found_again = {pair.other.id for pair in pairs.values()}
    rows += [ComparisonRow(None, f) for f in after if f.id in listed_after and f.id not in found_again]
    return FlightComparison(flight, earlier, candidates, gate, rows)


def _findings(session: Session, flight: Flight) -> tuple[list[Finding], set[int]]:
    """Every finding of the flight's list, weak ones too, in id order; and the ids of those it lists by default."""
    every = list_findings(session, flight_id=flight.id, sort="id", include_weak=True)
    listed = {f.id for f in list_findings(session, flight_id=flight.id, sort="id")}
    return every, listed
