"""The calibration fit: a located flight survives its cache form, the logistic fit recovers weights it was given,
and the reporting threshold is the one with the best F-beta (and the default is the one the shipped fit chose)."""

from __future__ import annotations

import numpy as np
import pytest

from iiw.pipelines.evidence import FrameView, load_calibration
from iiw.pipelines.frames import CameraModel
from iiw.pipelines.geometry.backproject import Observation
from iiw.pipelines.geometry.params import DEFAULT_LOCALIZATION
from training.calibration_data import LocatedFlight
from training.fit_calibration import choose_threshold, fit_logistic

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


def test_a_located_flight_comes_back_from_its_cache_form():
    again = LocatedFlight.of_cache(_flight().cached())
    assert [v.index for v in again.views] == list(range(10, 17)) and again.frames == [10, 11, 11, 13, 14, 16]
    assert [float(o.position[0]) for o in again.observations] == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    assert again.defects == _flight().defects


def test_the_threshold_is_the_one_with_the_best_f_beta():
    # Reported at t: the findings with probability >= t. By hand, F2 = 5PR / (4P + R): t <= 0.2 reports all six
    # (P 1/2, R 1: 0.833); t in (0.2, 0.3] five (P 3/5, R 1: 0.882); t in (0.3, 0.4] four (P 3/4, R 1: 0.9375);
    # t in (0.4, 0.6] three (P 2/3, R 2/3: 0.667); t in (0.6, 0.8] two (P 1, R 2/3: 0.714). The best band is
    # (0.3, 0.4], and of equal thresholds the highest is taken. F0.5 = 1.25PR / (0.25P + R) prefers (0.6, 0.8]
    # (0.909 against 0.789).
    probability = np.array([0.9, 0.8, 0.6, 0.4, 0.3, 0.2])
    real = np.array([True, True, False, True, False, False])
    assert choose_threshold(probability, real, beta=2.0) == pytest.approx(0.40)
    assert choose_threshold(probability, real, beta=0.5) == pytest.approx(0.80)


def test_the_default_reporting_threshold_is_the_one_the_shipped_fit_chose():
    assert DEFAULT_LOCALIZATION.report_threshold == load_calibration().report_threshold


def test_the_logistic_fit_recovers_the_weights_it_was_drawn_with():
    # 20000 findings whose labels are drawn from p = sigmoid(1.5 x0 - 2 x1 + 0.5): a fit with a negligible penalty
    # finds those weights to within a few standard errors (about 0.03 each here).
    rng = np.random.default_rng(3)
    x = rng.normal(size=(20000, 2))
    y = (rng.random(20000) < 1.0 / (1.0 + np.exp(-(x @ [1.5, -2.0] + 0.5)))).astype(np.float64)
    weights, bias = fit_logistic(x, y, penalty=1e-6)
    assert weights == pytest.approx([1.5, -2.0], abs=0.1)
    assert bias == pytest.approx(0.5, abs=0.1)
