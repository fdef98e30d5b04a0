"""Comparing two runs of a flight: which findings they share, which the second gained and which it lost.

Findings are matched by position: pairs of the same kind are taken closest first while they are within the
gate (default: the flight's fusion gate) and, where both have a crack line, their lines run within the gate of each
other too; each finding in at most one pair. Promoting a run carries reviews over along the same pairs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sqlalchemy.orm import Session

from iiw.pipelines.fusion.lines import shape_distance
from iiw.server.errors import BadInput
from iiw.server.findings.service import list_findings
from iiw.server.models import Finding, Flight, ProcessingRun
from iiw.server.runs.service import get_run


@dataclass(frozen=True)
class MatchedPair:
    base: Finding
    other: Finding
    distance_m: float


@dataclass(frozen=True)
class RunComparison:
    base: ProcessingRun
    other: ProcessingRun
    gate_m: float
    matched: list[MatchedPair]
    gained: list[Finding]
    lost: list[Finding]


def compare_runs(
    session: Session, *, flight: Flight, base: int, other: int, gate_m: float | None = None
) -> RunComparison:
    """Findings of run `other` against run `base` (run numbers); gate_m: the matching distance in metres."""
    gate = flight.fusion_gate_m if gate_m is None else gate_m
    if gate <= 0:
        raise BadInput(f"the matching gate must be positive, not {gate} m")
    base_run, other_run = (get_run(session, flight_id=flight.id, number=n) for n in (base, other))
    for run in (base_run, other_run):
        if run.status != "complete":
            raise BadInput(f"run {run.number} of flight {flight.name!r} is {run.status}; only complete runs compare")
    # Every finding of both runs, weak ones too: a comparison shows what a change of chain or detector did, and a
    # finding that drops below the reporting threshold in one run is not "lost" from the other.
    before = list_findings(session, flight_id=flight.id, run=base, sort="id", include_weak=True)
    after = list_findings(session, flight_id=flight.id, run=other, sort="id", include_weak=True)
    matched = match_by_position(before, after, gate_m=gate)
    paired_before = {id(p.base) for p in matched}
    paired_after = {id(p.other) for p in matched}
    return RunComparison(
        base=base_run,
        other=other_run,
        gate_m=gate,
        matched=matched,
        gained=[f for f in after if id(f) not in paired_after],
        lost=[f for f in before if id(f) not in paired_before],
    )


def match_by_position(before: list[Finding], after: list[Finding], *, gate_m: float) -> list[MatchedPair]:
    """Closest-first one-to-one pairs of same-kind findings no farther apart than gate_m, whose crack lines (where
    both have one) run no farther apart than gate_m either (pipelines.fusion.lines.shape_distance)."""
    if not before or not after:
        return []
    a = np.array([[f.x, f.y, f.z] for f in before])
    b = np.array([[f.x, f.y, f.z] for f in after])
    distance = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    candidates = sorted(
        (float(distance[i, j]), i, j)
        for i in range(len(before))
        for j in range(len(after))
        if distance[i, j] <= gate_m and before[i].kind == after[j].kind and _lines_agree(before[i], after[j], gate_m)
    )
    used_before: set[int] = set()
    used_after: set[int] = set()
    pairs = []
    for d, i, j in candidates:
        if i in used_before or j in used_after:
            continue
        used_before.add(i)
        used_after.add(j)
        pairs.append(MatchedPair(before[i], after[j], d))
    return pairs


def _lines_agree(a: Finding, b: Finding, gate_m: float) -> bool:
    if not a.polyline or not b.polyline:
        return True
    return shape_distance(np.asarray(a.polyline, float), np.asarray(b.polyline, float)) <= gate_m
