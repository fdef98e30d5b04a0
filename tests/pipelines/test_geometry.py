"""ACIS-style localization: back-projection, the camera rig of ACIS Eq. 2, crack sizing, duplicate fusion
(Algorithm 1) and the voxel-downsampled structure cloud, against hand-computed numbers."""

from __future__ import annotations

import numpy as np
import pytest

from iiw.pipelines.detect.types import Detection
from iiw.pipelines.errors import ParameterError
from iiw.pipelines.frames import CameraModel
from iiw.pipelines.fusion.acis import fuse_observations
from iiw.pipelines.geometry.backproject import Observation, detection_depth, locate_detection, pixel_to_camera
from iiw.pipelines.geometry.poses import rotation_about, transform_points
from iiw.pipelines.geometry.sizing import crack_length_m

ACIS_RIG = np.array([[0, 0, 1, 0.13], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1]], dtype=float)


def acis_rig() -> np.ndarray:
    """Camera to body: rotated +90 deg about y, then -90 deg about the new z; 0.13 m along body x."""
    rig = np.eye(4)
    rig[:3, :3] = rotation_about("y", 90) @ rotation_about("z", -90)
    rig[:3, 3] = [0.13, 0, 0]
    return rig


def yawed_body_pose() -> np.ndarray:
    """Body at (2, 1, 0.5) yawed +90 deg: body x points along world y."""
    pose = np.eye(4)
    pose[:3, :3] = rotation_about("z", 90)
    pose[:3, 3] = [2, 1, 0.5]
    return pose


def test_pixel_to_camera_by_hand():
    camera = CameraModel(fx=500, fy=400, cx=320, cy=240, width=640, height=480)
    # x = (420 - 320) * 2 / 500, y = (140 - 240) * 2 / 400
    np.testing.assert_allclose(pixel_to_camera(420, 140, 2.0, camera=camera), [0.4, -0.5, 2.0])
    many = pixel_to_camera(np.array([320, 420]), np.array([240, 140]), np.array([1.0, 2.0]), camera=camera)
    np.testing.assert_allclose(many, [[0, 0, 1], [0.4, -0.5, 2.0]])


def test_acis_rig_of_eq2():
    np.testing.assert_allclose(acis_rig(), ACIS_RIG, atol=1e-12)
    # The camera looks along body x; camera right (x) is body -y, camera down (y) is body -z.
    np.testing.assert_allclose(transform_points(ACIS_RIG, [[0, 0, 1]]), [[1.13, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(transform_points(ACIS_RIG, [[0.1, 0.2, 1]]), [[1.13, -0.1, -0.2]], atol=1e-12)
    # Yaw +90 deg takes body (1.13, -0.1, -0.2) to (0.1, 1.13, -0.2); then add the body position.
    np.testing.assert_allclose(
        transform_points(yawed_body_pose(), [[1.13, -0.1, -0.2]]), [[2.1, 2.13, 0.3]], atol=1e-12
    )


def rig_camera() -> CameraModel:
    return CameraModel(fx=500, fy=500, cx=320, cy=240, width=640, height=480, camera_to_body=ACIS_RIG)


def line_detection(x0: int, y0: int, size: int = 21, kind: str = "crack") -> Detection:
    """A size x size box whose mask is its middle row: a horizontal crack `size` pixels long."""
    mask = np.zeros((size, size), dtype=bool)
    mask[size // 2] = True
    return Detection(kind=kind, confidence=0.8, bbox=(x0, y0, x0 + size, y0 + size), mask=mask)


def test_locate_detection_through_rig_and_pose():
    camera = rig_camera()
    # Box centre ((360 + 381 - 1) / 2, (330 + 351 - 1) / 2) = (370, 340): camera (0.1, 0.2, 1) at 1 m.
    detection = line_detection(360, 330)
    depth = np.full((480, 640), 3.0, dtype=np.float32)  # background behind the crack
    crack_row = depth[340, 360:381]
    crack_row[:] = [0.98, 1.0, 1.02] * 7
    crack_row[::4] = 0.0  # holes on the crack are ignored, not taken as 0 m
    before = depth.copy()
    observation = locate_detection(detection, depth=depth, camera=camera, body_to_world=yawed_body_pose())
    np.testing.assert_array_equal(depth, before)
    assert observation.depth_m == pytest.approx(1.0)
    np.testing.assert_allclose(observation.position, [2.1, 2.13, 0.3], atol=1e-9)
    # Camera centre: body (0.13, 0, 0) yawed to (0, 0.13, 0), plus the body position.
    np.testing.assert_allclose(observation.camera_position, [2.0, 1.13, 0.5], atol=1e-12)
    assert (observation.kind, observation.confidence, observation.truncated) == ("crack", 0.8, False)
    assert observation.length_m == pytest.approx(21 * 1.0 / 500)


def test_truncated_when_box_touches_the_border():
    camera = rig_camera()
    depth = np.ones((480, 640), dtype=np.float32)
    located = [
        locate_detection(line_detection(x0, y0), depth=depth, camera=camera, body_to_world=np.eye(4)).truncated
        for x0, y0 in [(0, 100), (100, 0), (640 - 21, 100), (100, 480 - 21), (1, 1)]
    ]
    assert located == [True, True, True, True, False]


def test_detection_depth_median_and_fallbacks():
    detection = line_detection(0, 0, size=5)
    depth = np.zeros((5, 5), dtype=np.float32)
    depth[2] = [0.0, 2.0, 0.0, 4.0, 9.0]
    depth[0, 0] = 1.0
    assert detection_depth(depth, detection=detection) == pytest.approx(4.0)  # median of 2, 4, 9
    depth[2] = 0.0
    depth[4, 4] = 3.0
    assert detection_depth(depth, detection=detection) == pytest.approx(2.0)  # box: median of 1, 3
    depth[:] = 0.0
    assert detection_depth(depth, detection=detection) is None
    no_depth = np.zeros((480, 640), np.float32)
    assert locate_detection(detection, depth=no_depth, camera=rig_camera(), body_to_world=np.eye(4)) is None


def test_crack_length_by_hand():
    camera = CameraModel(fx=500, fy=400, cx=0, cy=0, width=100, height=100)
    horizontal = np.zeros((10, 60), dtype=bool)
    horizontal[4, 5:55] = True
    assert crack_length_m(horizontal, depth_m=2.0, camera=camera) == pytest.approx(50 * 2.0 / 500)
    vertical = np.zeros((60, 10), dtype=bool)
    vertical[10:50, 3:5] = True  # two pixels wide: width does not count as length
    assert crack_length_m(vertical, depth_m=1.0, camera=camera) == pytest.approx(40 * 1.0 / 400)
    square = CameraModel(fx=500, fy=500, cx=0, cy=0, width=100, height=100)
    diagonal = np.eye(30, dtype=bool)
    assert crack_length_m(diagonal, depth_m=1.0, camera=square) == pytest.approx((29 * np.sqrt(2) + 1) / 500)
    assert crack_length_m(np.zeros((4, 4), bool), depth_m=1.0, camera=square) == 0.0


def observation(
    x: float, *, kind: str = "crack", truncated: bool = False, confidence: float = 0.5, length_m: float = 0.05
) -> Observation:
    return Observation(
        position=np.array([x, 0.0, 0.0]),
        camera_position=np.array([x, 0.0, -1.0]),
        depth_m=1.0,
        kind=kind,
        confidence=confidence,
        length_m=length_m,
        truncated=truncated,
    )


def test_fusion_gate_and_kind():
    assert len(fuse_observations([observation(0.0), observation(0.1)])) == 1  # 100 mm apart
    assert len(fuse_observations([observation(0.0), observation(0.2)])) == 2  # 200 mm apart
    assert len(fuse_observations([observation(0.0), observation(0.1, kind="scratch")])) == 2
    assert len(fuse_observations([observation(0.0), observation(0.2)], gate_m=0.25)) == 1


def test_fusion_summaries():
    clusters = fuse_observations(
        [
            observation(0.00, confidence=0.4, length_m=0.04),
            observation(0.08, truncated=True, confidence=0.9, length_m=0.01),
            observation(1.00, kind="crack"),
            observation(0.04, confidence=0.6, length_m=0.06),
        ]
    )
    assert [c.members for c in clusters] == [[0, 1, 3], [2]]
    first = clusters[0]
    assert (first.kind, first.observation_count) == ("crack", 3)
    np.testing.assert_allclose(first.position, [0.02, 0, 0])  # the truncated member is left out of the mean
    assert first.confidence == 0.9
    assert first.length_m == pytest.approx(0.05)  # median of 0.04 and 0.06
    only_truncated = fuse_observations([observation(0.0, truncated=True), observation(0.1, truncated=True)])
    np.testing.assert_allclose(only_truncated[0].position, [0.05, 0, 0])


def test_fusion_measures_to_the_current_cluster_position():
    def members(*xs: float) -> list[list[int]]:
        return [cluster.members for cluster in fuse_observations([observation(x) for x in xs])]

    # 0 and 0.1 merge at 0.05; 0.19 is 0.14 from there (but 0.19 from the first member): joins.
    assert members(0, 0.1, 0.19) == [[0, 1, 2]]
    # 0 and 0.12 merge at 0.06; 0.24 is 0.18 from there (only 0.12 from the last member): new cluster.
    assert members(0, 0.12, 0.24) == [[0, 1], [2]]


def test_fusion_joins_the_nearest_cluster():
    clusters = fuse_observations([observation(0.0), observation(0.2), observation(0.12)])
    assert [c.members for c in clusters] == [[0], [1, 2]]


def test_fusion_rejects_bad_gate():
    with pytest.raises(ParameterError, match="gate_m"):
        fuse_observations([], gate_m=0)


def test_fusion_keeps_two_defects_of_one_frame_apart():
    """Two cracks 60 mm apart, both seen in frames 0 and 1: two findings with two observations each."""
    seen = [observation(0.0), observation(0.06), observation(0.005), observation(0.065)]
    clusters = fuse_observations(seen, frames=[0, 0, 1, 1])
    assert [c.members for c in clusters] == [[0, 2], [1, 3]]
    assert np.allclose(clusters[0].position[0], 0.0025) and np.allclose(clusters[1].position[0], 0.0625)
    # Without frames this is the paper's rule, which fuses them all.
    assert [c.members for c in fuse_observations(seen)] == [[0, 1, 2, 3]]
    with pytest.raises(ParameterError, match="frames has 3 entries for 4 observations"):
        fuse_observations(seen, frames=[0, 0, 1])
