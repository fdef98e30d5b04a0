"""Fusing observations across frames. fuse_observations is ACIS Algorithm 1, keeping the duplicates as cluster
members; fuse_cracks is IIW's (its docstring, below).

ACIS: observations are taken in order; one within gate_m (ACIS: 150 mm) of an existing cluster of the same kind
joins the nearest such cluster, otherwise it starts a new one. Distances are to the cluster's current
position, which is updated as members join.

One refinement over the paper: when the frame of each observation is given, an observation never joins a
cluster that already holds one from its own frame. The detector separated those two defects in one image,
so they are two cracks, however close; without this, the 150 mm gate fuses neighbouring cracks into one. The
one exception is a view cut by the image border, where the detector may break one crack into stretches of one
line: those join one finding.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.geometry.backproject import Observation
from iiw.pipelines.geometry.sizing import polyline_length


@dataclass(frozen=True)
class Cluster:
    """One defect seen in one or more observations.

    members: indices into the fused observation list, in order. position: (3,) float64 world metres,
    the mean of the members that are not truncated (all members when every one is). confidence: the
    members' maximum. length_m: median length of the same members as the position.
    """

    members: list[int]
    kind: str
    position: np.ndarray
    confidence: float
    length_m: float

    @property
    def observation_count(self) -> int:
        return len(self.members)


def _summarise(members: list[int], observations: Sequence[Observation]) -> Cluster:
    seen = [observations[i] for i in members]
    # A box cut by the image border is centred on the visible part only, which biases position and length.
    whole = [o for o in seen if not o.truncated] or seen
    return Cluster(
        members=list(members),
        kind=seen[0].kind,
        position=np.mean([o.position for o in whole], axis=0),
        confidence=max(o.confidence for o in seen),
        length_m=float(np.median([o.length_m for o in whole])),
    )


def fuse_observations(
    observations: Sequence[Observation], *, gate_m: float = 0.15, frames: Sequence[int] | None = None
) -> list[Cluster]:
    """Group observations of the same defect. gate_m: metres; an observation joins a cluster of its kind
    whose position is closer than gate_m (the nearest, if several). frames: optional frame index of each
    observation; a cluster already seen in an observation's frame is not a candidate for it.
    Returns clusters in order of creation."""
    if not gate_m > 0:
        raise ParameterError(f"gate_m must be a positive distance in metres, not {gate_m!r}")
    if frames is not None and len(frames) != len(observations):
        raise ParameterError(f"frames has {len(frames)} entries for {len(observations)} observations")
    clusters: list[Cluster] = []
    for index, observation in enumerate(observations):
        candidates = [
            (float(np.linalg.norm(cluster.position - observation.position)), number)
            for number, cluster in enumerate(clusters)
            if cluster.kind == observation.kind
            and (frames is None or all(frames[m] != frames[index] for m in cluster.members))
        ]
        close = [candidate for candidate in candidates if candidate[0] < gate_m]
        if close:
            _, nearest = min(close)
            clusters[nearest] = _summarise([*clusters[nearest].members, index], observations)
        else:
            clusters.append(_summarise([index], observations))
    return clusters


@dataclass(frozen=True)
class FusedCrack:
    """One defect fused from the observations of IIW's locate_crack (pipelines.geometry.backproject).

    members: indices into the observation list. position: (3,) world metres, the robust, covariance-weighted
    mean of the members that are not truncated (all members when every one is). covariance: (3, 3) m^2 of that
    mean, scaled up when the members scatter more than their own covariances allow. length_m: the longest
    consistent length of the same members (longest_consistent_length; of those that were cut at the crack's
    rivet, when enough were: _measured_from_rivets); width_max_m, width_mean_m: their medians
    (None when not measured). polyline: (N, 3) world metres, the most typical member's crack line moved onto the
    fused position. view: (3,) mean unit viewing direction.
    """

    members: list[int]
    kind: str
    position: np.ndarray
    covariance: np.ndarray
    confidence: float
    length_m: float | None
    width_max_m: float | None
    width_mean_m: float | None
    polyline: np.ndarray | None
    view: np.ndarray

    @property
    def observation_count(self) -> int:
        return len(self.members)


# Members within _FULL_WEIGHT_SIGMAS (Mahalanobis, scaled by the members' robust spread) count fully; beyond,
# their weight falls smoothly (a biweight taper) to zero at _ZERO_WEIGHT_SIGMAS.
_FULL_WEIGHT_SIGMAS = 3.0
_ZERO_WEIGHT_SIGMAS = 6.0
# The median of a chi distribution with 3 degrees of freedom: what the median Mahalanobis distance of honest
# covariances is.
_CHI3_MEDIAN = 1.538
_FUSION_ITERATIONS = 10
# A nanometre: far below any position's uncertainty, so further iterations change nothing that matters.
_CONVERGED_M = 1e-9


def robust_mean(positions: np.ndarray, covariances: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Robust information-form mean of (N, 3) positions with (N, 3, 3) covariances.

    Starts at the coordinate-wise median; a member's weight is 1 up to 3 sigmas (Mahalanobis distance, in units
    of the members' own spread when that is wider than the covariances say) and tapers to 0 at 6, so an
    observation placed at a wrong depth is dropped without over-confident covariances dropping good ones.
    Returns the (3,) mean and its (3, 3) covariance, the latter multiplied by the reduced chi-square of the
    weighted residuals when that exceeds 1.
    """
    positions = np.asarray(positions, dtype=np.float64)
    if len(positions) == 1:
        # What the iteration below converges to at once; fusion asks it of every new observation, live included.
        return positions[0].copy(), np.array(covariances[0], dtype=np.float64)
    information = np.linalg.inv(np.asarray(covariances, dtype=np.float64))
    weights = np.ones(len(positions))
    mean = np.median(positions, axis=0)
    for _ in range(_FUSION_ITERATIONS):
        previous = mean
        offsets = positions - mean
        mahalanobis = np.sqrt(np.einsum("ni,nij,nj->n", offsets, information, offsets))
        spread = max(1.0, float(np.median(mahalanobis)) / _CHI3_MEDIAN)
        u = np.clip((mahalanobis / spread - _FULL_WEIGHT_SIGMAS) / (_ZERO_WEIGHT_SIGMAS - _FULL_WEIGHT_SIGMAS), 0, 1)
        weights = (1.0 - u * u) ** 2
        if not weights.any():
            weights = np.ones(len(positions))
        total = np.einsum("n,nij->ij", weights, information)
        mean = np.linalg.solve(total, np.einsum("n,nij,nj->i", weights, information, positions))
        if np.max(np.abs(mean - previous)) < _CONVERGED_M:
            break
    total = np.einsum("n,nij->ij", weights, information)
    covariance = np.linalg.inv(total)
    if len(positions) > 1:
        offsets = positions - mean
        chi_square = float(np.einsum("n,ni,nij,nj->", weights, offsets, information, offsets))
        covariance *= max(1.0, chi_square / (3 * (len(positions) - 1)))
    return mean, covariance


def shape_distance(a: np.ndarray, b: np.ndarray, *, view: np.ndarray | None = None) -> float:
    """How far apart two crack lines (N, 3) and (M, 3) run, metres: the median distance from the points of
    one to the other line, taken the way round that gives the smaller value (a line that is part of the other
    one, cut off at the image border, is at distance ~0).

    view: (3,) viewing direction; distances along it are left out, since depth error moves a whole line along
    the ray while two different cracks lie apart across it.
    """
    if view is not None:
        unit = np.asarray(view, dtype=np.float64) / np.linalg.norm(view)
        across = np.eye(3) - np.outer(unit, unit)
        a, b = a @ across, b @ across
    return min(median_distance_to_line(a, b), median_distance_to_line(b, a))


def median_distance_to_line(points: np.ndarray, line: np.ndarray) -> float:
    """Median over (N, 3) points of the distance to the nearest segment of an (M, 3) polyline."""
    return float(np.median(_nearest_on_line(points, line)[0]))


def _nearest_on_line(points: np.ndarray, line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For (N, 3) points, the distance to the nearest point of an (M, 3) polyline and that point's arc length
    along it: two (N,) arrays."""
    if len(line) == 1:
        return np.linalg.norm(points - line[0], axis=1), np.zeros(len(points))
    start, along = line[:-1], np.diff(line, axis=0)
    t = np.clip(
        np.einsum("nmk,mk->nm", points[:, None] - start[None], along) / np.maximum((along**2).sum(axis=1), 1e-18),
        0.0,
        1.0,
    )
    gaps = np.linalg.norm(points[:, None] - (start[None] + t[..., None] * along[None]), axis=2)
    segment = np.argmin(gaps, axis=1)
    rows = np.arange(len(points))
    offsets = np.concatenate([[0.0], np.cumsum(np.linalg.norm(along, axis=1))])
    return gaps[rows, segment], offsets[segment] + t[rows, segment] * np.linalg.norm(along[segment], axis=1)


# A length counts as consistent with the others up to this many robust standard deviations above their median,
# the deviation being at least _LENGTH_SPREAD_FLOOR of the median (so that identical lengths do not make every
# slightly longer one an outlier).
_LENGTH_CONSISTENCY_SIGMAS = 3.0
_LENGTH_SPREAD_FLOOR = 0.03


def longest_consistent_length(lengths: Sequence[float | None]) -> float | None:
    """A crack's length from the lengths (metres) of its observations: the longest that is not an outlier
    (at most median + 3 robust sigmas, sigma = max(1.4826 MAD, 3 % of the median)). None when none is known.

    Not the median: an observation loses a crack's ends far more often than it gains length (a faint end
    fades below the detector's threshold, noise breaks the line), so the median is biased short; the single
    longest could be a merge with something else, which the outlier test removes.
    """
    known = np.array([v for v in lengths if v is not None], dtype=np.float64)
    if not known.size:
        return None
    median = float(np.median(known))
    sigma = max(1.4826 * float(np.median(np.abs(known - median))), _LENGTH_SPREAD_FLOOR * median)
    return float(known[known <= median + _LENGTH_CONSISTENCY_SIGMAS * sigma].max())


# A crack's length is taken from the views that found its rivet once at least this many did, and at least
# this share of its views: one stray rim at a free end must not choose the length.
_MIN_RIVET_VIEWS = 2
_MIN_RIVET_VIEW_SHARE = 0.25


def _measured_from_rivets(views: list[Observation]) -> list[Observation]:
    """The views to take a crack's length from: those that cut it at the most rivet rims, when enough did (a
    view that missed the rivet a crack starts from measured it across the rivet), else all of them."""
    most = max((o.rivet_ends or 0) for o in views)
    at_rivets = [o for o in views if (o.rivet_ends or 0) == most]
    enough = len(at_rivets) >= max(_MIN_RIVET_VIEWS, _MIN_RIVET_VIEW_SHARE * len(views))
    return at_rivets if most and enough else views


def _fuse(members: list[int], observations: Sequence[Observation]) -> FusedCrack:
    seen = [observations[i] for i in members]
    whole = [o for o in seen if not o.truncated] or seen
    position, covariance = robust_mean(np.array([o.position for o in whole]), np.array([o.covariance for o in whole]))

    def median_of(values):
        known = [v for v in values if v is not None]
        return float(np.median(known)) if known else None

    length = longest_consistent_length([o.length_m for o in _measured_from_rivets(whole)])
    typical = min(whole, key=lambda o: abs(o.length_m - length) if length is not None else 0.0)
    polyline = None if typical.polyline is None else typical.polyline + (position - typical.position)
    return FusedCrack(
        members=sorted(members),
        kind=seen[0].kind,
        position=position,
        covariance=covariance,
        confidence=max(o.confidence for o in seen),
        length_m=length,
        width_max_m=median_of(o.width_max_m for o in whole),
        width_mean_m=median_of(o.width_mean_m for o in whole),
        polyline=polyline,
        view=_unit(np.mean([_unit(o.position - o.camera_position) for o in seen], axis=0)),
    )


def _unit(vector: np.ndarray) -> np.ndarray:
    return vector / max(float(np.linalg.norm(vector)), 1e-12)


def _compatible(a: FusedCrack, b: FusedCrack, *, observations, frames, gate_m, shape_gate_m, depth_gate_m) -> bool:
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
    spans = []
    for pieces in (pieces_a, pieces_b):
        spans.append([])
        for piece in pieces:
            distances, positions = _nearest_on_line(piece @ across, line)
            if np.median(distances) >= shape_gate_m:
                return False
            spans[-1].append((positions.min(), positions.max()))
    for low_a, high_a in spans[0]:
        for low_b, high_b in spans[1]:
            overlap = min(high_a, high_b) - max(low_a, low_b)
            if overlap > _MAX_STRETCH_OVERLAP * max(min(high_a - low_a, high_b - low_b), 1e-9):
                return False
    return True


def _crack_tests(
    *, observations: Sequence[Observation], gate_m: float, shape_gate_m: float, depth_gate_m: float, frames
) -> dict:
    """The keyword arguments of _compatible, checked."""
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


def _require_covariances(observations: Sequence[Observation]) -> None:
    missing = [i for i, o in enumerate(observations) if o.covariance is None]
    if missing:
        raise ParameterError(f"observation {missing[0]} has no covariance; fuse_cracks needs locate_crack's output")


def _join(found: list[FusedCrack], index: int, observations: Sequence[Observation], tests: dict) -> int:
    """Add observation `index` to the nearest compatible finding in `found` (re-fused), or as a new finding;
    returns its position in `found`."""
    alone = _fuse([index], observations)
    candidates = [
        (float(np.linalg.norm(f.position - observations[index].position)), number)
        for number, f in enumerate(found)
        if _compatible(f, alone, **tests)
    ]
    if not candidates:
        found.append(alone)
        return len(found) - 1
    _, nearest = min(candidates)
    found[nearest] = _fuse([*found[nearest].members, index], observations)
    return nearest


def fuse_cracks(
    observations: Sequence[Observation],
    *,
    gate_m: float = 0.15,
    shape_gate_m: float = 0.015,
    depth_gate_m: float = 0.5,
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
    tests = _crack_tests(
        observations=observations, gate_m=gate_m, shape_gate_m=shape_gate_m, depth_gate_m=depth_gate_m, frames=frames
    )
    if frames is not None and len(frames) != len(observations):
        raise ParameterError(f"frames has {len(frames)} entries for {len(observations)} observations")
    _require_covariances(observations)
    found: list[FusedCrack] = []
    for index in range(len(observations)):
        _join(found, index, observations, tests)
    merged = True
    while merged:
        merged = False
        for i in range(len(found)):
            for j in range(i + 1, len(found)):
                if _compatible(found[i], found[j], **tests):
                    found[i] = _fuse(found[i].members + found[j].members, observations)
                    del found[j]
                    merged = True
                    break
            if merged:
                break
    return sorted(found, key=lambda f: f.members[0])


@dataclass(frozen=True)
class FusionUpdate:
    """What one frame changed in a CrackFusion. A finding's key is the index of its first observation; it
    stays its key while the finding exists. changed: key -> finding, for findings created or changed by the
    frame. removed: keys of findings merged into another one (which is in `changed`)."""

    changed: dict[int, FusedCrack]
    removed: set[int]


class CrackFusion:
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
        gate_m: float = 0.15,
        shape_gate_m: float = 0.015,
        depth_gate_m: float = 0.5,
        keep_same_frame_apart: bool = True,
    ):
        self.observations: list[Observation] = []
        self.frames: list[int] = []
        self.keep_same_frame_apart = keep_same_frame_apart
        self._tests = _crack_tests(
            observations=self.observations,
            gate_m=gate_m,
            shape_gate_m=shape_gate_m,
            depth_gate_m=depth_gate_m,
            frames=self.frames if keep_same_frame_apart else None,
        )
        self._found: list[FusedCrack] = []  # in order of their keys, as fuse_cracks keeps them

    @property
    def findings(self) -> list[FusedCrack]:
        return list(self._found)

    def add_frame(self, observations: Sequence[Observation], *, frame: int) -> FusionUpdate:
        """Fuse one frame's observations (all from frame index `frame`) into the findings."""
        _require_covariances(observations)
        first = len(self.observations)
        self.observations.extend(observations)
        self.frames.extend([frame] * len(observations))
        changed = {
            self._found[_join(self._found, index, self.observations, self._tests)].members[0]
            for index in range(first, len(self.observations))
        }
        removed: set[int] = set()
        unchecked = set(changed)
        while unchecked:
            key = min(unchecked)
            position = next(i for i, f in enumerate(self._found) if f.members[0] == key)
            partner = next(
                (
                    i
                    for i, f in enumerate(self._found)
                    if i != position and _compatible(self._found[position], f, **self._tests)
                ),
                None,
            )
            if partner is None:
                unchecked.discard(key)
                continue
            kept, gone = sorted((position, partner))
            gone_key = self._found[gone].members[0]
            self._found[kept] = _fuse(self._found[kept].members + self._found[gone].members, self.observations)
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
