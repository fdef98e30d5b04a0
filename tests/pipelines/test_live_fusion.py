"""CrackFusion (live sessions): fusing frame by frame by fuse_cracks' rules, with findings that keep their keys."""

from __future__ import annotations

import numpy as np

from iiw.pipelines.fusion.incremental import CrackFusion
from iiw.pipelines.fusion.multiview import compatible, crack_tests, fuse_cracks, fuse_members, within_gates
from tests.pipelines.test_localization import seen


def _fuse_by_frame(observations, frames):
    fusion = CrackFusion()
    updates = []
    for frame in sorted(set(frames)):
        updates.append(
            fusion.add_frame([o for o, f in zip(observations, frames, strict=False) if f == frame], frame=frame)
        )
    return fusion, updates


def test_frame_by_frame_keeps_neighbours_apart_and_joins_the_same_crack():
    # fuse_cracks' case (tests/pipelines/test_localization.py), by hand: the crack seen three times (once at a wrong
    # depth), its parallel neighbour 30 mm away twice, a scratch at the first crack's place once.
    line = np.array([[-0.03, 0.0, 1.0], [0.0, 0.0, 1.0], [0.03, 0.0, 1.0]])
    neighbour = line + [0.0, 0.03, 0.0]
    observations = [
        seen([0, 0, 1], line=line),
        seen([0, 0.03, 1], line=neighbour),
        seen([0.001, 0, 1], line=line + [0.001, 0, 0]),
        seen([0.001, 0.03, 1], line=neighbour + [0.001, 0, 0]),
        seen([0.0, 0.0, 1.3], line=line + [0, 0, 0.3]),
        seen([0, 0, 1], line=line, kind="scratch"),
    ]
    fusion, updates = _fuse_by_frame(observations, [0, 0, 1, 1, 2, 2])
    assert [f.members for f in fusion.findings] == [[0, 2, 4], [1, 3], [5]]
    np.testing.assert_allclose(fusion.findings[0].position, [0.0005, 0, 1], atol=1e-6)
    # Keys are first observations: frame 1 changed findings 0 and 1, frame 2 changed 0 and created 5.
    assert [sorted(u.changed) for u in updates] == [[0, 1], [0, 1], [0, 5]]
    assert all(not u.removed for u in updates)


def test_findings_that_drift_together_merge_and_the_earlier_key_stays():
    # Two streams of a 300 mm crack start 200 mm apart and walk towards each other, one observation a frame.
    # Frame 4 (x = -0.02) joins the left finding, now at the mean of -0.1, -0.06, -0.02 = -0.06 m, 140 mm from
    # the right one at 0.08 m: inside the 150 mm gate with overlapping lines, so the two merge into key 0.
    xs = [-0.1, 0.1, -0.06, 0.06, -0.02, 0.02]
    line = np.column_stack([np.linspace(-0.15, 0.15, 11), np.zeros(11), np.ones(11)])
    observations = [seen([x, 0, 1], line=line + [x, 0, 0]) for x in xs]
    fusion, updates = _fuse_by_frame(observations, list(range(len(xs))))
    assert [len(u.changed) for u in updates[:4]] == [1, 1, 1, 1] and all(not u.removed for u in updates[:4])
    assert sorted(updates[4].changed) == [0] and updates[4].removed == {1}
    assert updates[4].changed[0].members == [0, 1, 2, 3, 4]
    assert [f.members for f in fusion.findings] == [list(range(6))]
    assert [f.members for f in fusion.batch()] == [f.members for f in fuse_cracks(observations, frames=range(6))]


def test_same_frame_observations_never_fuse_and_batch_is_fuse_cracks():
    rng = np.random.default_rng(7)
    positions = rng.uniform(-0.3, 0.3, (40, 3)) * [1, 1, 0] + [0, 0, 1]
    frames = sorted(rng.integers(0, 10, 40).tolist())
    observations = [seen(p) for p in positions]
    fusion, _ = _fuse_by_frame(observations, frames)
    for finding in fusion.findings:
        assert len({frames[m] for m in finding.members}) == len(finding.members)
    assert sorted(m for f in fusion.findings for m in f.members) == list(range(40))
    reference = fuse_cracks(observations, frames=frames)
    assert [f.members for f in fusion.batch()] == [f.members for f in reference]


def test_the_gate_prefilter_never_drops_a_pair_that_fusion_would_join():
    # within_gates spares compatible() only pairs it rejects: over random findings around the gates' edges (across
    # the ray and along it, from many viewing directions), every compatible pair is among the prefilter's.
    rng = np.random.default_rng(11)
    tests = crack_tests(observations=[], gate_m=0.15, shape_gate_m=0.5, depth_gate_m=0.3, frames=None)
    anchor = fuse_members([0], [seen([0, 0, 1], camera=(0, 0, 0), line=[[-0.01, 0, 1], [0.01, 0, 1]])])
    joined = 0
    for _ in range(400):
        offset = rng.normal(size=3) * rng.uniform(0.05, 0.4)
        camera = rng.normal(size=3) + [0, 0, -1]
        other = anchor.position + offset
        finding = fuse_members([0], [seen(other, camera=camera, line=[other - [0.01, 0, 0], other + [0.01, 0, 0]])])
        accepted = compatible(anchor, finding, **tests)
        joined += accepted
        assert not accepted or within_gates([finding], anchor, tests) == [0]
    assert joined > 50  # the sample reached well inside the gates, not only past them
    # A finding 0.16 m across the ray (gate 0.15 m) is left out before any test, and so is one of another kind.
    far = fuse_members([0], [seen([0.16, 0, 1], camera=(0, 0, 0))])
    scratch = fuse_members([0], [seen([0, 0, 1], camera=(0, 0, 0), kind="scratch")])
    assert within_gates([anchor, far, scratch, anchor], anchor, tests, after=0) == [3]
