"""Multi-view crack fusion: IIW's observations (crack line, covariance) of one crack fused into one finding.

See fuse_cracks. A view cut by the image border, where the detector may break one crack into stretches of one
line, is the one case where two detections of one frame join one finding.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.fusion.lengths import consistent_length, measured_from_rivets
from iiw.pipelines.fusion.lines import boxes_apart, nearest_on_line, shape_distance
from iiw.pipelines.fusion.robust import robust_mean
from iiw.pipelines.geometry.backproject import Observation
from iiw.pipelines.geometry.params import DEFAULT_LOCALIZATION
from iiw.pipelines.geometry.sizing import polyline_length
from iiw.pipelines.statistics import median


@dataclass(frozen=True)
class FusedCrack:
    """One defect fused from the observations of IIW's locate_crack (pipelines.geometry.backproject).

    members: indices into the observation list. position: (3,) world metres, the robust, covariance-weighted
    mean of the members that are not truncated (all members when every one is). covariance: (3, 3) m^2 of that
    mean, scaled up when the members scatter more than their own covariances allow. length_m: the longest
    consistent length of the same members (consistent_length; of those that were cut at the crack's rivet,
    when enough were: measured_from_rivets) and length_sigma_m its uncertainty, the robust spread of those
    views' lengths (None from a single view); width_max_m, width_mean_m: their medians
    (None when not measured). polyline: (N, 3) world metres, the most typical member's crack line moved onto the
    fused position. view: (3,) mean unit viewing direction.
    """

    members: list[int]
    kind: str
    position: np.ndarray
    covariance: np.ndarray
    confidence: float
    length_m: float | None
    length_sigma_m: float | None
    width_max_m: float | None
    width_mean_m: float | None
    polyline: np.ndarray | None
    view: np.ndarray

    @property
    def observation_count(self) -> int:
        return len(self.members)


def fuse_members(members: list[int], observations: Sequence[Observation]) -> FusedCrack:
    seen = [observations[i] for i in members]
    whole = [o for o in seen if not o.truncated] or seen
    position, covariance = robust_mean(np.array([o.position for o in whole]), np.array([o.covariance for o in whole]))

    def median_of(values):
        known = [v for v in values if v is not None]
        return float(median(np.array(known))) if known else None

    fused_length = consistent_length([o.length_m for o in measured_from_rivets(whole)])
    length = None if fused_length is None else fused_length.length_m
    typical = min(whole, key=lambda o: abs(o.length_m - length) if length is not None else 0.0)
    polyline = None if typical.polyline is None else typical.polyline + (position - typical.position)
    return FusedCrack(
        members=sorted(members),
        kind=seen[0].kind,
        position=position,
        covariance=covariance,
        confidence=max(o.confidence for o in seen),
        length_m=length,
        length_sigma_m=None if fused_length is None else fused_length.sigma_m,
        width_max_m=median_of(o.width_max_m for o in whole),
        width_mean_m=median_of(o.width_mean_m for o in whole),
        polyline=polyline,
        view=_unit(np.mean([_unit(o.position - o.camera_position) for o in seen], axis=0)),
    )


def _unit(vector: np.ndarray) -> np.ndarray:
    return vector / max(float(np.linalg.norm(vector)), 1e-12)


def compatible(a: FusedCrack, b: FusedCrack, *, observations, frames, gate_m, shape_gate_m, depth_gate_m) -> bool:
    """Same kind; closer than gate_m across the viewing ray and depth_gate_m along it; lines that run together
    (shape_gate_m, across the ray); never seen in one frame, unless what each saw there is a different stretch
    of one crack line (_stretches_of_one_line)."""
    if a.kind != b.kind:
        return False
    view = _unit(a.view + b.view)
    offset = a.position - b.position
    along = float(offset @ view)
    if np.linalg.norm(offset - along * view) >= gate_m or abs(along) >= max(depth_gate_m, gate_m):
        return False
    if a.polyline is not None and b.polyline is not None:
        if shape_distance(a.polyline, b.polyline, view=view) >= shape_gate_m:
            return False
    if frames is not None:
        for frame in {frames[m] for m in a.members} & {frames[m] for m in b.members}:
            seen = [[observations[m] for m in f.members if frames[m] == frame] for f in (a, b)]
            pieces = [[o.polyline for o in side] for side in seen]
            # Only a view cut by the image border breaks a crack up: elsewhere two detections are two cracks.
            cut = any(o.truncated for side in seen for o in side)
            if (
                not cut
                or a.polyline is None
                or b.polyline is None
                or not _stretches_of_one_line(
                    *pieces, line=max(a.polyline, b.polyline, key=polyline_length), view=view, shape_gate_m=shape_gate_m
                )
            ):
                return False
    return True


# Two detections of one frame are stretches of one crack if they overlap along it by at most this fraction of
# the shorter one.
_MAX_STRETCH_OVERLAP = 0.25


def _stretches_of_one_line(
    pieces_a: list[np.ndarray], pieces_b: list[np.ndarray], *, line: np.ndarray, view: np.ndarray, shape_gate_m: float
) -> bool:
    """Whether the crack lines (each (N, 3)) that one frame gave two findings are stretches of one crack
    `line` (M, 3) that the detector broke apart (near the image border): every piece runs
    along `line` (median distance across the view under shape_gate_m) and no piece of one finding overlaps
    one of the other along it by more than _MAX_STRETCH_OVERLAP. Two cracks side by side fail the first test;
    one stretch seen twice, the second."""
    across = np.eye(3) - np.outer(view, view)
    line = line @ across
    spans: list[list[tuple[float, float]]] = []
    for pieces in (pieces_a, pieces_b):
        spans.append([])
        for piece in pieces:
            distances, positions = nearest_on_line(piece @ across, line)
            if median(distances) >= shape_gate_m:
                return False
            spans[-1].append((positions.min(), positions.max()))
    for low_a, high_a in spans[0]:
        for low_b, high_b in spans[1]:
            overlap = min(high_a, high_b) - max(low_a, low_b)
            if overlap > _MAX_STRETCH_OVERLAP * max(min(high_a - low_a, high_b - low_b), 1e-9):
                return False
    return True


def crack_tests(
    *, observations: Sequence[Observation], gate_m: float, shape_gate_m: float, depth_gate_m: float, frames
) -> dict:
    """The keyword arguments of compatible(), checked."""
    if not gate_m > 0 or not shape_gate_m > 0:
        raise ParameterError(
            f"gate_m and shape_gate_m must be positive distances in metres, not {gate_m!r}, {shape_gate_m!r}"
        )
    return {
        "observations": observations,
        "frames": frames,
        "gate_m": gate_m,
        "shape_gate_m": shape_gate_m,
        "depth_gate_m": depth_gate_m,
    }


def within_gates(found: Sequence[FusedCrack], finding: FusedCrack, tests: dict, *, after: int = -1) -> list[int]:
    """Indices (after `after`, in order) of the findings of `finding`'s kind that pass compatible()'s gates with
    it, across the viewing ray and along it, and whose crack line's bounding box (across the ray) lies nearer
    `finding`'s than shape_gate_m (boxes_apart), computed for all of them at once (with
    a hair of slack for rounding). It only spares compatible() pairs that it would reject, so fusion's result is
    the same; without it a flight of a few hundred detections spends most of its fusion time testing pairs one
    by one (nine in ten near pairs are two lines side by side)."""
    rest = found[after + 1 :]
    if not rest:
        return []
    positions = np.array([f.position for f in rest])
    views = np.array([f.view for f in rest]) + finding.view
    views /= np.maximum(np.linalg.norm(views, axis=1, keepdims=True), 1e-12)
    offsets = positions - finding.position
    along = np.einsum("nk,nk->n", offsets, views)
    across = np.linalg.norm(offsets - along[:, None] * views, axis=1)
    slack = 1e-9
    near = (across < tests["gate_m"] + slack) & (np.abs(along) < max(tests["depth_gate_m"], tests["gate_m"]) + slack)
    kept = [int(k) for k in np.flatnonzero(near) if rest[int(k)].kind == finding.kind]
    if kept and finding.polyline is not None:
        apart = boxes_apart(
            finding.polyline, [rest[k].polyline for k in kept], views=views[kept], distance=tests["shape_gate_m"]
        )
        kept = [k for k, box_apart in zip(kept, apart, strict=True) if not box_apart]
    return [after + 1 + k for k in kept]


def require_covariances(observations: Sequence[Observation]) -> None:
    missing = [i for i, o in enumerate(observations) if o.covariance is None]
    if missing:
        raise ParameterError(f"observation {missing[0]} has no covariance; fuse_cracks needs locate_crack's output")


def join_finding(found: list[FusedCrack], index: int, observations: Sequence[Observation], tests: dict) -> int:
    """Add observation `index` to the nearest compatible finding in `found` (re-fused), or as a new finding;
    returns its position in `found`."""
    alone = fuse_members([index], observations)
    candidates = [
        (float(np.linalg.norm(found[number].position - alone.position)), number)
        for number in within_gates(found, alone, tests)
        if compatible(found[number], alone, **tests)
    ]
    if not candidates:
        found.append(alone)
        return len(found) - 1
    _, nearest = min(candidates)
    found[nearest] = fuse_members([*found[nearest].members, index], observations)
    return nearest


def merge_drifted(found: list[FusedCrack], observations: Sequence[Observation], tests: dict) -> None:
    """Merge, in place, the first compatible pair (in list order) into the earlier finding, again and again
    until no pair is left to merge. A pair's test depends only on its two findings (their members), so a pair
    found incompatible is not tested again while neither changes: a pass after a merge re-tests only pairs with
    the merged finding, and the result is that of re-testing every pair."""
    incompatible: set[tuple[tuple[int, ...], tuple[int, ...]]] = set()
    merged = True
    while merged:
        merged = False
        for i in range(len(found)):
            for j in within_gates(found, found[i], tests, after=i):
                pair = (tuple(found[i].members), tuple(found[j].members))
                if pair in incompatible:
                    continue
                if not compatible(found[i], found[j], **tests):
                    incompatible.add(pair)
                    continue
                found[i] = fuse_members(found[i].members + found[j].members, observations)
                del found[j]
                merged = True
                break
            if merged:
                break


def fuse_cracks(
    observations: Sequence[Observation],
    *,
    gate_m: float = DEFAULT_LOCALIZATION.gate_m,
    shape_gate_m: float = DEFAULT_LOCALIZATION.shape_gate_m,
    depth_gate_m: float = DEFAULT_LOCALIZATION.depth_gate_m,
    frames: Sequence[int] | None = None,
) -> list[FusedCrack]:
    """Group IIW observations (with covariance and polyline) into findings.

    An observation joins the nearest finding of its kind closer than gate_m metres across the viewing ray
    (and depth_gate_m along it: a wrong depth moves an observation along its ray, and the robust fusion drops
    it), whose crack line its own follows within shape_gate_m (median distance, across the ray), and that was
    not seen in the observation's own frame (frames: frame index of each observation, optional) unless, in a
    view cut by the image border, the two are stretches of one crack line. Findings are
    re-fused as members join; afterwards, findings that have drifted together (the same tests, between fused
    findings) are merged until none is left to merge. Returns findings in order of their first observation.
    """
    if frames is not None and len(frames) != len(observations):
        raise ParameterError(f"frames has {len(frames)} entries for {len(observations)} observations")
    joiner = CrackJoiner(
        gate_m=gate_m, shape_gate_m=shape_gate_m, depth_gate_m=depth_gate_m, keep_frames_apart=frames is not None
    )
    joiner.join(observations, frames=frames if frames is not None else [0] * len(observations))
    return joiner.finish()


class CrackJoiner:
    """fuse_cracks in two steps, for observations that arrive in order (an ingest's frames): each joins the
    findings so far as it comes (`join`), and `finish`, once, merges the findings that drifted together. The
    findings are those of fuse_cracks over all the observations. keep_frames_apart: whether the frame of each
    observation keeps it from a finding already seen in that frame (fuse_cracks' `frames`)."""

    def __init__(self, *, gate_m: float, shape_gate_m: float, depth_gate_m: float, keep_frames_apart: bool):
        self.observations: list[Observation] = []
        self.frames: list[int] = []
        self._tests = crack_tests(
            observations=self.observations,
            gate_m=gate_m,
            shape_gate_m=shape_gate_m,
            depth_gate_m=depth_gate_m,
            frames=self.frames if keep_frames_apart else None,
        )
        self._found: list[FusedCrack] = []

    def join(self, observations: Sequence[Observation], *, frames: Sequence[int]) -> None:
        """Observations (in order) and the frame index of each join the findings."""
        require_covariances(observations)
        first = len(self.observations)
        self.observations.extend(observations)
        self.frames.extend(frames)
        for index in range(first, len(self.observations)):
            join_finding(self._found, index, self.observations, self._tests)

    def finish(self) -> list[FusedCrack]:
        """The findings, drifted ones merged, in order of their first observation."""
        merge_drifted(self._found, self.observations, self._tests)
        return sorted(self._found, key=lambda f: f.members[0])
