"""Evidence per finding on hand-built flights where the right frame sets are known, its features, and the
calibration model's arithmetic."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.evidence import (
    FEATURE_NAMES,
    CalibrationModel,
    Evidence,
    FrameView,
    assess_findings,
    evidence_features,
    finding_evidence,
    project_points,
)
from iiw.pipelines.evidence.visibility import DEPTH_STEP
from iiw.pipelines.frames import CameraModel
from iiw.pipelines.geometry.backproject import Observation
from iiw.pipelines.geometry.params import LocalizationParams

CAMERA = CameraModel(fx=500.0, fy=500.0, cx=320.0, cy=240.0, width=640, height=480)
# A 100 mm crack, 5 mm wide as measured, on the wall z = 1 m; cameras look along +z.
LINE = np.array([[-0.05, 0.0, 1.0], [0.0, 0.0, 1.0], [0.05, 0.0, 1.0]])
WIDTH_M = 0.005
TESTS = {"margin_px": 8.0, "min_width_px": 1.5, "depth_noise_per_m2": 0.005}
# The depth a FrameView keeps of a 640 x 480 frame.
_COARSE = (480 // DEPTH_STEP, 640 // DEPTH_STEP)


def _pose(x: float, z: float = 0.0) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, 3] = [x, 0.0, z]
    return pose


def _wall_depth(pose: np.ndarray, *, step: int = DEPTH_STEP) -> np.ndarray:
    """The depth of the wall z = 1 as a camera at `pose` (looking along +z) sees it, every step-th pixel."""
    return np.full((CAMERA.height // step, CAMERA.width // step), 1.0 - pose[2, 3], dtype=np.float32)


def _flight() -> list[FrameView]:
    """Frames 0-9 sweep 20 mm apart in front of the crack at 1 m, except frame 5, whose depth has a step 0.5 m in
    front of the wall (something between camera and crack), and frame 7, 3 m back (the crack 0.8 px wide there);
    frames 10-14 are 2 m to the side (the crack out of the image), frame 14 also turned round."""
    views = []
    for index in range(15):
        pose = _pose(0.02 * index if index < 10 else 2.0 + 0.02 * index, z=-2.0 if index == 7 else 0.0)
        if index == 14:
            pose[:3, :3] = np.diag([-1.0, 1.0, -1.0])
        depth = _wall_depth(pose)
        if index == 5:
            depth[:, :] = 0.5
        views.append(FrameView(index=index, camera=CAMERA, camera_to_world=pose, depth=depth))
    return views


def test_frames_in_view_occluded_unresolved_and_detected_are_exact():
    evidence = finding_evidence(LINE, detected=[0, 1, 2, 3], views=_flight(), width_m=WIDTH_M, **TESTS)
    assert evidence.detected == (0, 1, 2, 3)
    assert evidence.missed == (4, 6, 8, 9)
    assert evidence.occluded == (5,)
    assert evidence.unresolved == (7,)
    assert (evidence.frames_in_view, evidence.frames_detected) == (8, 4)
    assert evidence.record() == {
        "frames_in_view": 8,
        "frames_detected": 4,
        "detected": [0, 1, 2, 3],
        "missed": [4, 6, 8, 9],
        "occluded": [5],
        "unresolved": [7],
    }


def test_a_detection_counts_as_seen_whatever_the_test_says():
    # Frame 5 is occluded by the test, frame 12 out of view; a detection in either still proves it was seen.
    evidence = finding_evidence(LINE, detected=[5, 12], views=_flight(), width_m=WIDTH_M, **TESTS)
    assert evidence.detected == (5, 12)
    assert evidence.missed == (0, 1, 2, 3, 4, 6, 8, 9)
    assert evidence.occluded == ()
    assert (evidence.frames_in_view, evidence.frames_detected) == (10, 2)


def test_margin_depth_agreement_and_missing_depth():
    # From x = 0.8 m even the crack's right end is left of the image: u = 320 + 500 (0.05 - 0.8) = -55 px.
    far_left = FrameView(index=0, camera=CAMERA, camera_to_world=_pose(0.8), depth=_wall_depth(_pose(0.8)))
    # A line floating 0.2 m in front of the wall the depth sees disagrees with it: not where the surface is.
    floating = FrameView(index=1, camera=CAMERA, camera_to_world=_pose(0.0), depth=np.full(_COARSE, 1.2, np.float32))
    # No depth at all, or depth missing (0) under the line: nothing says it is hidden.
    no_depth = FrameView(index=2, camera=CAMERA, camera_to_world=_pose(0.0), depth=None)
    holes = FrameView(index=3, camera=CAMERA, camera_to_world=_pose(0.0), depth=np.zeros(_COARSE, np.float32))
    # Within the depth noise (3 sigma of 0.005 z^2 is 15 mm at 1 m): agrees.
    noisy = FrameView(index=4, camera=CAMERA, camera_to_world=_pose(0.0), depth=np.full(_COARSE, 1.012, np.float32))
    evidence = finding_evidence(
        LINE, detected=[], views=[far_left, floating, no_depth, holes, noisy], width_m=None, **TESTS
    )
    assert evidence.missed == (2, 3, 4)
    assert evidence.occluded == (1,)
    assert evidence.unresolved == ()  # no width: the test is skipped


def test_half_the_line_in_view_with_the_margin():
    # A camera at x = 0.5 m looks at u = 320 + 500 (x_w - 0.5): the image's left edge (u = 8, with the margin) is
    # at x_w = 0.5 - 312 / 500 = -0.124 m. A line from -0.2 to 0 m has 0.124 / 0.2 = 62 % of its length inside,
    # from -0.2 to -0.1 m only 24 %: the first is in view, the second not.
    view = FrameView(index=0, camera=CAMERA, camera_to_world=_pose(0.5), depth=None)
    longer = np.column_stack([np.linspace(-0.2, 0.0, 101), np.zeros(101), np.ones(101)])
    shorter = np.column_stack([np.linspace(-0.2, -0.1, 101), np.zeros(101), np.ones(101)])
    for line, expected in ((longer, (0,)), (shorter, ())):
        evidence = finding_evidence(line, detected=[], views=[view], width_m=None, **TESTS)
        assert evidence.missed == expected


def test_projection_matches_opencv_with_distortion():
    camera = CameraModel(
        fx=610.0, fy=605.0, cx=330.0, cy=245.0, width=640, height=480, distortion=(-0.12, 0.05, 0.001, -0.002, 0.01)
    )
    rng = np.random.default_rng(3)
    points = rng.uniform([-0.4, -0.3, 0.8], [0.4, 0.3, 2.0], size=(20, 3))
    pose = np.eye(4)
    pose[:3, :3] = cv2.Rodrigues(np.array([0.05, -0.1, 0.02]))[0]
    pose[:3, 3] = [0.1, -0.05, 0.2]
    ours = project_points(points, camera=camera, camera_to_world=pose)
    world_to_camera = np.linalg.inv(pose)
    expected, _ = cv2.projectPoints(
        points,
        cv2.Rodrigues(world_to_camera[:3, :3])[0],
        world_to_camera[:3, 3],
        camera.matrix,
        camera.distortion_array,
    )
    np.testing.assert_allclose(ours[:, :2], expected.reshape(-1, 2), atol=1e-6)
    np.testing.assert_allclose(ours[:, 2], (points @ world_to_camera[:3, :3].T + world_to_camera[:3, 3])[:, 2])


def _observation(position, *, confidence=0.9, length_m=0.1, direction=(1.0, 0.0, 0.0), width_m=0.005) -> Observation:
    position = np.asarray(position, dtype=np.float64)
    half = 0.5 * length_m * np.asarray(direction, dtype=np.float64)
    return Observation(
        position=position,
        camera_position=np.zeros(3),
        depth_m=1.0,
        kind="crack",
        confidence=confidence,
        length_m=length_m,
        truncated=False,
        covariance=np.eye(3) * 1e-6,
        polyline=np.array([position - half, position, position + half]),
        width_max_m=width_m * 1.2,
        width_mean_m=width_m,
    )


def test_features_by_hand():
    # Three views: positions 0, 3 and 4 mm from the fused position (median 3 mm), lengths 100, 100, 130 mm
    # (median 100, MAD 0 -> spread 0), widths 4, 5, 7 mm (median 5, deviations 1, 0, 2 -> MAD 1, spread 0.2), the
    # third line turned 90 degrees (doubled angles 0, 0, 180: resultant length |1 + 1 - 1| / 3 = 1/3, spread 2/3).
    members = [
        _observation([0.0, 0.0, 1.0], confidence=0.6, width_m=0.004),
        _observation([0.003, 0.0, 1.0], confidence=0.9),
        _observation([0.0, 0.004, 1.0], confidence=0.9, length_m=0.13, direction=(0.0, 1.0, 0.0), width_m=0.007),
    ]
    evidence = Evidence(detected=(0, 1, 2), missed=(3, 4, 5, 6, 7, 8, 9))
    features = dict(
        zip(
            FEATURE_NAMES,
            evidence_features(
                evidence, members=members, position=np.array([0.0, 0.0, 1.0]), length_m=0.12, flight_range_m=0.5
            ),
            strict=True,
        )
    )
    assert features["log_frames_detected"] == pytest.approx(np.log(3))
    assert features["log_frames_in_view"] == pytest.approx(np.log(10))
    assert features["detected_share"] == pytest.approx(0.3)
    assert features["log_frames_missed"] == pytest.approx(np.log(8))
    assert features["max_score"] == pytest.approx(0.9)
    assert features["mean_score"] == pytest.approx(0.8)
    assert features["log_position_spread_mm"] == pytest.approx(np.log(4.0))
    assert features["length_spread"] == pytest.approx(0.0)
    assert features["width_spread"] == pytest.approx(0.2)
    assert features["log_width_mm"] == pytest.approx(np.log(6.0))
    assert features["orientation_spread"] == pytest.approx(2 / 3)
    assert features["log_length_mm"] == pytest.approx(np.log(121.0))
    assert features["log_length_mm_squared"] == pytest.approx(np.log(121.0) ** 2)
    # Widths 4, 5, 7 mm, each seen at 1 m: 4, 5, 7 mrad (median 5).
    assert features["log_width_mrad"] == pytest.approx(np.log(6.0))
    assert features["log_width_mrad_squared"] == pytest.approx(np.log(6.0) ** 2)
    assert features["log_relative_range"] == pytest.approx(np.log(2.0))  # seen at 1 m, the flight at 0.5 m
    # Every line is straight: lateral deviation 0, the log of the floor.
    assert features["log_lateral_deviation"] == pytest.approx(np.log(1e-3))
    assert features["log_length_x_log_frames_detected"] == pytest.approx(np.log(121.0) * np.log(3))


def test_lateral_deviation_by_hand():
    # Two lines bent 10 mm out of a 100 mm chord, one straight. The bent ones' points lie -1/3, 2/3, -1/3 of 10 mm
    # across their mean: an RMS of sqrt((1 + 4 + 1) / 27) * 10 mm = sqrt(2) / 3 * 10 mm, over an extent of 100 mm.
    # The median of the three deviations is the bent ones'.
    bent = np.array([[-0.05, 0.0, 1.0], [0.0, 0.01, 1.0], [0.05, 0.0, 1.0]])
    members = [
        replace(_observation([0.0, 0.0, 1.0]), polyline=bent),
        replace(_observation([0.0, 0.0, 1.0]), polyline=bent + [0.0, 0.0, 0.001]),
        _observation([0.0, 0.0, 1.0]),
    ]
    features = dict(
        zip(
            FEATURE_NAMES,
            evidence_features(
                Evidence(detected=(0, 1, 2), missed=()),
                members=members,
                position=np.array([0.0, 0.0, 1.0]),
                length_m=0.1,
                flight_range_m=1.0,
            ),
            strict=True,
        )
    )
    deviation = np.sqrt(2.0) / 3.0 * 0.01 / 0.1
    assert features["log_lateral_deviation"] == pytest.approx(np.log(1e-3 + deviation))


def _model(weights, bias=0.0) -> CalibrationModel:
    count = len(FEATURE_NAMES)
    return CalibrationModel(
        features=FEATURE_NAMES,
        mean=np.zeros(count),
        scale=np.full(count, 2.0),
        weights=np.asarray(weights, dtype=np.float64),
        bias=bias,
    )


def test_calibration_probability_and_its_file_form():
    weights = np.zeros(len(FEATURE_NAMES))
    weights[0] = 1.0
    model = _model(weights, bias=-1.0)
    features = np.zeros(len(FEATURE_NAMES))
    features[0] = 4.0  # standardised: 4 / 2 = 2; logit 2 - 1 = 1
    assert float(model.probability(features)) == pytest.approx(1 / (1 + np.exp(-1.0)))
    again = CalibrationModel.of_json(model.to_json())
    assert float(again.probability(features)) == pytest.approx(float(model.probability(features)))
    with pytest.raises(ParameterError, match="refit it"):
        CalibrationModel.of_json({**model.to_json(), "features": ["frames"]})


class _Fused:
    """A fused finding as assess_findings reads it."""

    def __init__(self, members, position, *, polyline=None, width_mean_m=None):
        self.members, self.position, self.length_m = members, np.asarray(position), 0.1
        self.polyline, self.width_mean_m = polyline, width_mean_m


def test_assess_findings_seen_often_outweighs_seen_once():
    # Two findings over the hand-built flight: the crack, detected in frames 0-4 and 6; and a point 60 mm beside
    # it, in view in the same frames, detected in frame 2 alone. A model that weighs the detected share gives the
    # first the higher probability; the detector's own score (0.95 for the one-off) is kept apart.
    observations = [_observation([0.0, 0.0, 1.0]) for _ in range(6)] + [_observation([0.0, 0.06, 1.0], confidence=0.95)]
    frames = [0, 1, 2, 3, 4, 6, 2]
    findings = [
        _Fused([0, 1, 2, 3, 4, 5], [0.0, 0.0, 1.0], polyline=LINE, width_mean_m=WIDTH_M),
        _Fused([6], [0.0, 0.06, 1.0]),
    ]
    weights = np.zeros(len(FEATURE_NAMES))
    weights[FEATURE_NAMES.index("detected_share")] = 4.0
    params = LocalizationParams()
    model = _model(weights, bias=-1.0)
    crack, one_off = assess_findings(
        findings,
        observations=observations,
        frames=frames,
        views=_flight(),
        params=params,
        model=model,
    )
    assert crack.evidence.detected == (0, 1, 2, 3, 4, 6)
    assert crack.evidence.missed == (8, 9)  # 5 occluded, 7 unresolved
    assert one_off.evidence.detected == (2,)
    assert one_off.evidence.missed == (0, 1, 3, 4, 6, 7, 8, 9)  # a point has no width: 7 counts; 5 is occluded
    # share 6/8 -> logit 4 * 0.75 / 2 - 1 = 0.5; 1/9 -> 4 * (1/9) / 2 - 1.
    assert crack.confidence == pytest.approx(1 / (1 + np.exp(-0.5)))
    assert one_off.confidence == pytest.approx(1 / (1 + np.exp(-(2 / 9 - 1))))
    assert one_off.detector_confidence == pytest.approx(0.95)
    with pytest.raises(ParameterError, match="frames has 1 entries"):
        assess_findings(findings, observations=observations, frames=[0], views=[], params=params, model=model)
