"""Reading an opinion's verdicts per detector: which frames it flags the target on, counting only hits of the
target's class (a dent next to a crack is not a second opinion on the crack), and what else it saw there."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from iiw.server.models import SecondOpinionVerdict

# Rivets and regions are looked at for cracks running from them.
DEFAULT_TARGET_KIND = "crack"


@dataclass
class DetectorTally:
    """One detector over the frames of one opinion."""

    detector: str
    frames: int = 0
    frames_flagged: int = 0  # frames where a hit of the target's class overlaps the target
    best_confidence: float | None = None  # of those hits
    other_kinds: set[str] = field(default_factory=set)  # classes of its other overlapping hits

    @property
    def flags(self) -> bool:
        return self.frames_flagged > 0


def target_kind(verdicts: Iterable[SecondOpinionVerdict]) -> str:
    """The class the opinion asks about, as its verdicts recorded it."""
    return next((v.evidence["target_kind"] for v in verdicts if v.evidence.get("target_kind")), DEFAULT_TARGET_KIND)


def tally(verdicts: Iterable[SecondOpinionVerdict], *, kind: str) -> list[DetectorTally]:
    """Per detector, in the order they first appear."""
    by_detector: dict[str, DetectorTally] = {}
    for verdict in verdicts:
        counted = by_detector.setdefault(verdict.detector, DetectorTally(verdict.detector))
        counted.frames += 1
        hits = verdict.evidence.get("hits", [])
        same = [h["confidence"] for h in hits if h["kind"] == kind]
        counted.other_kinds.update(h["kind"] for h in hits if h["kind"] != kind)
        if same:
            counted.frames_flagged += 1
            counted.best_confidence = max(counted.best_confidence or 0.0, *same)
    return list(by_detector.values())


def headline(tallies: list[DetectorTally], *, kind: str) -> str:
    """The summary line, e.g. "2 of 4 detectors flag a crack (baseline 3/3 frames, ...)"."""
    parts = [f"{t.detector} {t.frames_flagged}/{t.frames} frames" for t in tallies]
    agreeing = sum(t.flags for t in tallies)
    return f"{agreeing} of {len(tallies)} detectors flag a {kind} ({', '.join(parts)})"
