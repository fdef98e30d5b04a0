"""ACIS duplicate rejection (Algorithm 1), keeping the duplicates as cluster members.

Observations are taken in order; one within gate_m (ACIS: 150 mm) of an existing cluster of the same kind
joins the nearest such cluster, otherwise it starts a new one. Distances are to the cluster's current
position, which is updated as members join.

One refinement over the paper: when the frame of each observation is given, an observation never joins a
cluster that already holds one from its own frame. The detector separated those two defects in one image,
so they are two cracks, however close; without this, the 150 mm gate fuses neighbouring cracks into one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.geometry.backproject import Observation
from iiw.pipelines.geometry.params import DEFAULT_LOCALIZATION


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
    observations: Sequence[Observation],
    *,
    gate_m: float = DEFAULT_LOCALIZATION.gate_m,
    frames: Sequence[int] | None = None,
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
