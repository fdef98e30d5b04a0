"""The calibration fit's data: a flight thinned to every n-th frame keeps exactly those frames' views and
detections, and the logistic fit recovers weights it was given."""

from __future__ import annotations

import numpy as np
import pytest

from iiw.pipelines.evidence import FrameView
from iiw.pipelines.frames import CameraModel
from iiw.pipelines.geometry.backproject import Observation
from training.calibration_data import LocatedFlight, every_nth
from training.fit_calibration import fit_logistic

CAMERA = CameraModel(fx=500.0, fy=500.0, cx=320.0, cy=240.0, width=640, height=480)


def _observation(x: float) -> Observation:
    return Observation(
        position=np.array([x, 0.0, 1.0]),
        camera_position=np.zeros(3),
        depth_m=1.0,
        kind="crack",
        confidence=0.5,
        length_m=0.05,
        truncated=False,
    )


def _flight() -> LocatedFlight:
    """Frames 10-16; detections in frames 10, 11, 11, 13, 14 and 16, the k-th at x = k metres."""
    views = [FrameView(index=i, camera=CAMERA, camera_to_world=np.eye(4), depth=None) for i in range(10, 17)]
    frames = [10, 11, 11, 13, 14, 16]
    return LocatedFlight(
        name="hand-built",
        camera=CAMERA,
        views=views,
        observations=[_observation(float(k)) for k in range(len(frames))],
        frames=frames,
        defects=[{"kind": "crack", "polyline": [[0.0, 0.0, 1.0], [0.1, 0.0, 1.0]]}],
    )


def test_every_second_frame_keeps_those_frames_views_and_detections():
    thinned = every_nth(_flight(), 2)
    assert [v.index for v in thinned.views] == [10, 12, 14, 16]
    assert thinned.frames == [10, 14, 16]
    assert [float(o.position[0]) for o in thinned.observations] == [0.0, 4.0, 5.0]
    assert thinned.defects == _flight().defects and thinned.name == "hand-built-every-2"


def test_every_third_frame_and_the_flight_itself():
    thinned = every_nth(_flight(), 3)
    assert [v.index for v in thinned.views] == [10, 13, 16]
    assert thinned.frames == [10, 13, 16]
    whole = every_nth(_flight(), 1)
    assert whole.frames == _flight().frames and len(whole.views) == 7 and whole.name == "hand-built"
    with pytest.raises(ValueError, match="at least 1"):
        every_nth(_flight(), 0)


def test_the_logistic_fit_recovers_the_weights_it_was_drawn_with():
    # 20000 findings whose labels are drawn from p = sigmoid(1.5 x0 - 2 x1 + 0.5): a fit with a negligible penalty
    # finds those weights to within a few standard errors (about 0.03 each here).
    rng = np.random.default_rng(3)
    x = rng.normal(size=(20000, 2))
    y = (rng.random(20000) < 1.0 / (1.0 + np.exp(-(x @ [1.5, -2.0] + 0.5)))).astype(np.float64)
    weights, bias = fit_logistic(x, y, penalty=1e-6)
    assert weights == pytest.approx([1.5, -2.0], abs=0.1)
    assert bias == pytest.approx(0.5, abs=0.1)
