"""Multi-view crack fusion as a flight's frames arrive (live sessions), each finding keeping its key."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from iiw.pipelines.fusion.multiview import (
    CrackJoiner,
    FusedCrack,
    compatible,
    fuse_cracks,
    fuse_members,
    within_gates,
)
from iiw.pipelines.geometry.backproject import Observation
from iiw.pipelines.geometry.params import DEFAULT_LOCALIZATION


@dataclass(frozen=True)
class FusionUpdate:
    """What one frame changed in a CrackFusion. A finding's key is the index of its first observation; it
    stays its key while the finding exists. changed: key -> finding, for findings created or changed by the
    frame. removed: keys of findings merged into another one (which is in `changed`)."""

    changed: dict[int, FusedCrack]
    removed: set[int]


class CrackFusion(CrackJoiner):
    """fuse_cracks as a flight's frames arrive (live sessions): each frame's observations join the findings so
    far by the same tests (gate across and along the ray, kind, crack line, never two from one frame), and a
    finding that changed is merged with any finding it has become compatible with.

    The work per frame grows with the number of findings and with the members of the findings that change,
    not with the length of the flight: findings that no frame touched were already tested against each other,
    so only pairs with a changed finding are tested again. Merging as it goes, it can group differently from
    fuse_cracks over the whole flight in rare cases; `batch()` is that fusion, for when the flight ends.
    """

    def __init__(
        self,
        *,
        gate_m: float = DEFAULT_LOCALIZATION.gate_m,
        shape_gate_m: float = DEFAULT_LOCALIZATION.shape_gate_m,
        depth_gate_m: float = DEFAULT_LOCALIZATION.depth_gate_m,
        keep_same_frame_apart: bool = True,
    ):
        # The findings are kept in order of their keys, as fuse_cracks keeps them.
        super().__init__(
            gate_m=gate_m,
            shape_gate_m=shape_gate_m,
            depth_gate_m=depth_gate_m,
            keep_frames_apart=keep_same_frame_apart,
        )

    @property
    def findings(self) -> list[FusedCrack]:
        return list(self._found)

    def add_frame(self, observations: Sequence[Observation], *, frame: int) -> FusionUpdate:
        """Fuse one frame's observations (all from frame index `frame`) into the findings."""
        first = len(self.observations)
        self.join(observations, frames=[frame] * len(observations))
        # The findings the frame joined: those with a member from it (members are sorted, keys never change).
        changed = {f.members[0] for f in self._found if f.members[-1] >= first}
        removed: set[int] = set()
        unchecked = set(changed)
        while unchecked:
            key = min(unchecked)
            position = next(i for i, f in enumerate(self._found) if f.members[0] == key)
            partner = next(
                (
                    i
                    for i in within_gates(self._found, self._found[position], self._tests)
                    if i != position and compatible(self._found[position], self._found[i], **self._tests)
                ),
                None,
            )
            if partner is None:
                unchecked.discard(key)
                continue
            kept, gone = sorted((position, partner))
            gone_key = self._found[gone].members[0]
            self._found[kept] = fuse_members(self._found[kept].members + self._found[gone].members, self.observations)
            del self._found[gone]
            removed.add(gone_key)
            changed.discard(gone_key)
            unchecked.discard(gone_key)
            changed.add(self._found[kept].members[0])
            unchecked.add(self._found[kept].members[0])
        return FusionUpdate(changed={f.members[0]: f for f in self._found if f.members[0] in changed}, removed=removed)

    def batch(self) -> list[FusedCrack]:
        """fuse_cracks over every observation so far: what an ingest of the same frames finds."""
        tests = self._tests
        return fuse_cracks(
            self.observations,
            gate_m=tests["gate_m"],
            shape_gate_m=tests["shape_gate_m"],
            depth_gate_m=tests["depth_gate_m"],
            frames=tests["frames"],
        )
