"""IIW localization: distortion, rigs, pose interpolation, the crack-line observation, its uncertainty,
multi-view fusion and sizing, against hand-computed numbers, OpenCV and rendered ground truth."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from iiw.pipelines.detect.types import Detection
from iiw.pipelines.errors import ParameterError
from iiw.pipelines.frames import CameraModel
from iiw.pipelines.fusion.lines import boxes_apart, shape_distance
from iiw.pipelines.fusion.multiview import fuse_cracks
from iiw.pipelines.fusion.robust import robust_mean
from iiw.pipelines.geometry.backproject import Observation, locate_crack, pixel_rays, pixel_to_camera
from iiw.pipelines.geometry.params import LocalizationParams
from iiw.pipelines.geometry.poses import (
    interpolate_pose,
    matrix_to_quaternion,
    pose_matrix,
    quaternion_to_matrix,
    rotation_about,
    slerp,
)
from iiw.pipelines.geometry.rigs import ACIS_CAMERA_TO_BODY, compose_chain, preset
from iiw.pipelines.geometry.sizing import centre_line_px, polyline_length, widths_px
from iiw.pipelines.sample.panel import PANEL_X, TEXTURE_HEIGHT, TEXTURE_WIDTH, panel_to_world
from iiw.pipelines.sample.render import render_colour, render_depth
from iiw.pipelines.statistics import median

CAMERA = CameraModel(fx=500.0, fy=500.0, cx=320.0, cy=240.0, width=640, height=480)


# --- poses and rigs -------------------------------------------------------------------------------


def quaternion_about_z(degrees: float) -> np.ndarray:
    half = np.radians(degrees) / 2
    return np.array([0.0, 0.0, np.sin(half), np.cos(half)])


def test_slerp_turns_at_constant_rate_along_the_shorter_arc():
    q0, q1 = quaternion_about_z(0), quaternion_about_z(90)
    for t, degrees in [(0.0, 0), (0.25, 22.5), (0.5, 45), (1.0, 90)]:
        np.testing.assert_allclose(quaternion_to_matrix(slerp(q0, q1, t)), rotation_about("z", degrees), atol=1e-12)
    # -q1 is the same rotation: the interpolation still takes the 90 degree arc, not the 270 degree one.
    np.testing.assert_allclose(quaternion_to_matrix(slerp(q0, -q1, 0.5)), rotation_about("z", 45), atol=1e-12)
    # A general axis: halfway between identity and 120 degrees about (1, 1, 1) is 60 degrees about it.
    axis = np.ones(3) / np.sqrt(3)
    q = np.r_[axis * np.sin(np.radians(60)), np.cos(np.radians(60))]
    half = np.r_[axis * np.sin(np.radians(30)), np.cos(np.radians(30))]
    np.testing.assert_allclose(slerp([0, 0, 0, 1], q, 0.5), half, atol=1e-12)
    np.testing.assert_allclose(slerp(q, q, 0.3), q, atol=1e-12)


def test_interpolate_pose_inside_and_outside_the_track():
    times = np.array([1.0, 2.0])
    poses = np.stack([pose_matrix([0, 0, 0], quaternion_about_z(0)), pose_matrix([2, 4, 6], quaternion_about_z(60))])
    middle = interpolate_pose(times, poses, 1.25, tolerance_s=0.5)
    np.testing.assert_allclose(middle[:3, 3], [0.5, 1.0, 1.5])
    np.testing.assert_allclose(middle[:3, :3], rotation_about("z", 15), atol=1e-12)
    np.testing.assert_array_equal(interpolate_pose(times, poses, 2.1, tolerance_s=0.2), poses[1])
    assert interpolate_pose(times, poses, 2.5, tolerance_s=0.2) is None  # beyond the coverage: skipped
    assert interpolate_pose(times, poses, 1.5, tolerance_s=0.2) is None  # a tracking gap wider than tolerance


def test_rig_presets_and_chains():
    np.testing.assert_array_equal(preset("acis"), ACIS_CAMERA_TO_BODY)
    with pytest.raises(ParameterError, match="known rigs: acis, identity"):
        preset("gimbal")
    # Camera -> gimbal (tilted 10 deg about camera x) -> body (the ACIS rig): the chain composes outwards.
    tilt = np.eye(4)
    tilt[:3, :3] = rotation_about("x", 10)
    chained = compose_chain([tilt, "acis"])
    np.testing.assert_allclose(chained, ACIS_CAMERA_TO_BODY @ tilt)
    np.testing.assert_array_equal(compose_chain([]), np.eye(4))


# --- distortion -----------------------------------------------------------------------------------

DISTORTION = (-0.28, 0.09, 0.0012, -0.0008, -0.012)


def test_distortion_round_trip_against_opencv():
    camera = replace(CAMERA, distortion=DISTORTION)
    rng = np.random.default_rng(5)
    rays = rng.uniform([-0.55, -0.42], [0.55, 0.42], size=(50, 2))
    points = np.column_stack([rays, np.ones(len(rays))])
    pixels, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), camera.matrix, np.array(DISTORTION))
    pixels = pixels.reshape(-1, 2)
    found = pixel_rays(pixels[:, 0], pixels[:, 1], camera=camera)
    np.testing.assert_allclose(found, rays, atol=1e-8)
    # OpenCV's own undistortion agrees to its default five iterations' accuracy.
    reference = cv2.undistortPoints(pixels.reshape(-1, 1, 2), camera.matrix, np.array(DISTORTION)).reshape(-1, 2)
    np.testing.assert_allclose(found, reference, atol=3e-5)
    # A distorted pixel back-projects onto the original 3D point; without the model it would miss it.
    at_2m = pixel_to_camera(pixels[:, 0], pixels[:, 1], np.full(len(pixels), 2.0), camera=camera)
    np.testing.assert_allclose(at_2m, points * 2.0, atol=1e-4)
    assert np.abs(pixel_to_camera(pixels[:, 0], pixels[:, 1], 2.0, camera=CAMERA) - points * 2.0).max() > 0.01


# --- one observation ------------------------------------------------------------------------------


def crack_detection(row: int, x0: int, x1: int, *, width_px: int = 3) -> Detection:
    """A horizontal crack on image row `row` from column x0 to x1 (inclusive), width_px thick, in a padded box."""
    pad = 2
    bx0, by0 = x0 - pad, row - width_px // 2 - pad
    mask = np.zeros((width_px + 2 * pad, x1 - x0 + 1 + 2 * pad), dtype=bool)
    mask[pad : pad + width_px, pad : pad + x1 - x0 + 1] = True
    return Detection(kind="crack", confidence=0.9, bbox=(bx0, by0, bx0 + mask.shape[1], by0 + mask.shape[0]), mask=mask)


def tilted_plane_depth(camera: CameraModel) -> np.ndarray:
    """Depth of the plane 1 / z = 0.1 r_x + 0.5 (z = 2 m on the optical axis, tilted about the camera y axis)."""
    u = np.arange(camera.width)
    rays_x = (u - camera.cx) / camera.fx
    return np.tile((1.0 / (0.1 * rays_x + 0.5)).astype(np.float32), (camera.height, 1))


def test_crack_line_on_a_plane_through_holes_a_depth_step_and_outliers():
    camera = CAMERA
    depth = tilted_plane_depth(camera)
    detection = crack_detection(240, 270, 370)
    rng = np.random.default_rng(1)
    corrupted = depth.copy()
    corrupted[236:245, 260:380] += 0.02  # the crack (and its edges) look 20 mm deeper
    corrupted[200:280, 300:330] = 0.0  # a hole over the crack's middle
    spikes = rng.random(depth.shape) < 0.05
    corrupted[spikes] = rng.uniform(0.3, 6.0, spikes.sum())  # 5 % wild pixels
    observation = locate_crack(detection, depth=corrupted, camera=camera, body_to_world=np.eye(4))
    assert observation.depth_source == "plane"
    # Its ends, pixels (270, 240) and (370, 240), lie at 1 / z = 0.5 -+ 0.01 with x = z (u - cx) / fx; halfway
    # along the crack in 3D is their mean (on the tilted plane that is not the middle pixel).
    ends = [np.array([-0.1 / (0.5 - 0.01), 0.0, 1 / (0.5 - 0.01)]), np.array([0.1 / 0.51, 0.0, 1 / 0.51])]
    np.testing.assert_allclose(observation.position, np.mean(ends, axis=0), atol=0.0015)
    np.testing.assert_allclose(observation.length_m, np.linalg.norm(ends[1] - ends[0]), rtol=0.03)
    line_ends = sorted([observation.polyline[0], observation.polyline[-1]], key=lambda p: p[0])
    np.testing.assert_allclose(line_ends, ends, atol=0.012)
    # Three pixels wide at about 2 m: 3 * 2 / 500 = 12 mm.
    assert observation.width_mean_m == pytest.approx(0.012, rel=0.15)
    # The mask's own depth is 20 mm off everywhere: the 'mask' method inherits that, the plane does not.
    from_mask = locate_crack(
        detection,
        depth=corrupted,
        camera=camera,
        body_to_world=np.eye(4),
        params=LocalizationParams(depth_method="mask"),
    )
    assert from_mask.depth_source == "mask" and from_mask.position[2] == pytest.approx(2.02, abs=0.004)


def test_observation_covariance_from_the_noise_model_by_hand():
    camera = CAMERA
    depth = np.full((camera.height, camera.width), 1.0, np.float32)
    detection = crack_detection(240, 300, 340)
    params = LocalizationParams(
        pose_position_sigma_m=0.0, pose_rotation_sigma_deg=0.0, pixel_sigma_px=2.0, depth_noise_per_m2=0.01
    )
    observation = locate_crack(detection, depth=depth, camera=camera, body_to_world=np.eye(4), params=params)
    covariance = observation.covariance
    # On the optical axis at 1 m: across the ray, 2 px * 1 m / 500 px = 4 mm; along it, the correlated-noise
    # floor of a tenth of 0.01 * 1^2 = 1 mm (the plane's own fit error is far smaller on a perfect plane).
    np.testing.assert_allclose(np.sqrt(np.diag(covariance)), [0.004, 0.004, 0.001], rtol=0.02)
    # The pose adds its position variance to every axis and, through the 1 m lever arm, its attitude across it.
    posed = locate_crack(
        detection,
        depth=depth,
        camera=camera,
        body_to_world=np.eye(4),
        params=params.model_copy(update={"pose_position_sigma_m": 0.003, "pose_rotation_sigma_deg": 0.2}),
    )
    lever = np.radians(0.2) * 1.0
    expected = np.diag(covariance) + 0.003**2 + np.array([lever**2, lever**2, 0.0])
    np.testing.assert_allclose(np.diag(posed.covariance), expected, rtol=0.02)


def test_a_dark_line_on_a_depth_step_is_an_edge_not_a_crack():
    detection = crack_detection(240, 300, 340)
    # The panel (1 m) above the line, a wall 2 m behind it below: the line is the panel's edge.
    depth = np.full((CAMERA.height, CAMERA.width), 1.0, np.float32)
    depth[241:] = 3.0
    assert locate_crack(detection, depth=depth, camera=CAMERA, body_to_world=np.eye(4)) is None
    # A lap joint's 3 mm step is far under the 50 mm limit: a crack along it is a crack.
    depth[241:] = 1.003
    assert locate_crack(detection, depth=depth, camera=CAMERA, body_to_world=np.eye(4)) is not None
    # 0 turns the test off.
    depth[241:] = 3.0
    params = LocalizationParams(max_depth_step_m=0.0)
    assert locate_crack(detection, depth=depth, camera=CAMERA, body_to_world=np.eye(4), params=params) is not None


def test_a_line_far_behind_the_structure_in_view_is_not_on_it():
    detection = crack_detection(100, 300, 340)
    # The panel at 1.5 m fills the frame but for a band at the top where a wall 3 m behind it shows.
    depth = np.full((CAMERA.height, CAMERA.width), 1.5, np.float32)
    depth[:150] = 4.5
    assert locate_crack(detection, depth=depth, camera=CAMERA, body_to_world=np.eye(4)) is None
    # Only 0.5 m behind (2 m, 1.33 times the median 1.5 m: within 1.5 times it) it may be the structure: kept.
    depth[:150] = 2.0
    assert locate_crack(detection, depth=depth, camera=CAMERA, body_to_world=np.eye(4)).depth_m == pytest.approx(2.0)
    depth[:150] = 4.5
    params = LocalizationParams(max_beyond_scene_fraction=0.0)
    assert locate_crack(detection, depth=depth, camera=CAMERA, body_to_world=np.eye(4), params=params) is not None


def test_no_usable_depth_gives_no_observation():
    depth = np.zeros((CAMERA.height, CAMERA.width), np.float32)
    assert locate_crack(crack_detection(240, 300, 340), depth=depth, camera=CAMERA, body_to_world=np.eye(4)) is None


# --- sizing ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("degrees", [0, 20, 45, 70])
def test_centre_line_follows_a_thick_line_in_any_direction(degrees):
    mask = np.zeros((220, 220), np.uint8)
    direction = np.array([np.cos(np.radians(degrees)), np.sin(np.radians(degrees))])
    start, end = np.array([30.0, 30.0]), np.array([30.0, 30.0]) + 150 * direction
    cv2.line(mask, tuple(int(v) for v in start), tuple(int(v) for v in np.rint(end)), 1, 3)
    line = centre_line_px(mask.astype(bool))
    # The line runs along the stroke's axis, in its middle.
    offsets = (line - start) @ np.array([-direction[1], direction[0]])
    assert np.abs(offsets).max() < 1.0
    assert polyline_length(line) == pytest.approx(150, abs=4)
    assert np.median(widths_px(mask.astype(bool), line)) == pytest.approx(mask.sum() / 150, rel=0.1)


def rendered_crack(*, length_mm: float, width_mm: float, standoff_m: float):
    """A dark crack of known size painted on the sample panel and seen square-on by the sample's 600 px camera:
    its detection (the pixels darker than half way), depth, camera, body pose and the image."""
    texture = np.full((TEXTURE_HEIGHT, TEXTURE_WIDTH, 3), 170, np.uint8)
    # A capsule: every texel within width_mm / 2 of the centre segment, length_mm long, around (1500, 650).
    v, u = np.mgrid[600:701, 1400:1601].astype(float)
    along = np.clip(u - 1500.0, -length_mm / 2, length_mm / 2)
    inside = np.hypot(u - 1500.0 - along, v - 650.0) <= width_mm / 2
    texture[600:701, 1400:1601][inside] = 40
    camera = CameraModel(
        fx=600.0, fy=600.0, cx=424.0, cy=240.0, width=848, height=480, camera_to_body=ACIS_CAMERA_TO_BODY
    )
    centre = panel_to_world(np.array([[1500.0, 650.0]]))[0]
    body = np.eye(4)
    body[:3, 3] = [PANEL_X - standoff_m - 0.13, centre[1], centre[2]]
    camera_to_world = body @ ACIS_CAMERA_TO_BODY
    image = render_colour(texture, camera, camera_to_world)
    grey = image[..., 0].astype(float)
    mask = grey < (170 + 40) / 2  # half way between paint and crack: the crack's full width at half depth
    rows, cols = np.nonzero(mask)
    y0, y1, x0, x1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    detection = Detection(kind="crack", confidence=1.0, bbox=(x0, y0, x1, y1), mask=mask[y0:y1, x0:x1])
    return detection, render_depth(camera, camera_to_world), camera, body, image


@pytest.mark.parametrize("length_mm, width_mm, standoff_m", [(60.0, 3.0, 0.5), (40.0, 5.0, 1.0)])
def test_length_and_width_of_a_rendered_crack_of_known_size(length_mm, width_mm, standoff_m):
    detection, depth, camera, body, _ = rendered_crack(length_mm=length_mm, width_mm=width_mm, standoff_m=standoff_m)
    observation = locate_crack(detection, depth=depth, camera=camera, body_to_world=body)
    assert observation.length_m * 1000 == pytest.approx(length_mm, rel=0.05)
    assert observation.width_mean_m * 1000 == pytest.approx(width_mm, rel=0.2)
    assert observation.width_max_m >= observation.width_mean_m
    np.testing.assert_allclose(observation.position, panel_to_world(np.array([[1500.0, 650.0]]))[0], atol=0.002)


@pytest.mark.parametrize("length_mm, width_mm, standoff_m", [(60.0, 3.0, 0.5), (40.0, 2.0, 1.0), (40.0, 5.0, 1.0)])
def test_with_its_image_a_rendered_crack_is_measured_to_its_painted_tips(length_mm, width_mm, standoff_m):
    # A capsule painted length_mm between the centres of its round ends, in whole 1 mm texels: end to end its
    # paint reaches length_mm + width_mm, plus up to half a texel at either end.
    detection, depth, camera, body, image = rendered_crack(
        length_mm=length_mm, width_mm=width_mm, standoff_m=standoff_m
    )
    observation = locate_crack(detection, depth=depth, camera=camera, body_to_world=body, image=image)
    assert length_mm <= observation.length_m * 1000 <= length_mm + width_mm + 1.0
    np.testing.assert_allclose(observation.position, panel_to_world(np.array([[1500.0, 650.0]]))[0], atol=0.002)


# --- fusion ---------------------------------------------------------------------------------------


def seen(
    position, *, covariance=None, line=None, kind="crack", camera=(0.0, 0.0, -1.0), truncated=False, length=0.05
) -> Observation:
    position = np.asarray(position, dtype=float)
    line = np.asarray(line if line is not None else [position - [0.02, 0, 0], position + [0.02, 0, 0]], dtype=float)
    return Observation(
        position=position,
        camera_position=np.asarray(camera, dtype=float),
        depth_m=1.0,
        kind=kind,
        confidence=0.7,
        length_m=length,
        truncated=truncated,
        covariance=np.diag([1e-6, 1e-6, 1e-6]) if covariance is None else np.asarray(covariance, dtype=float),
        polyline=line,
        width_max_m=0.002,
        width_mean_m=0.0015,
    )


def test_robust_mean_weights_by_information_by_hand():
    # Two observations along x with variances 1 and 4 mm^2: the mean is (4 * 0 + 1 * 5) / 5 = 1 mm; its variance
    # 1 / (1 + 1/4) = 0.8 mm^2 times the reduced chi-square (1^2/1 + 4^2/4) / 3 = 5/3: 4/3 mm^2.
    mm2 = 1e-6
    mean, covariance = robust_mean(
        np.array([[0.0, 0, 0], [0.005, 0, 0]]), np.array([np.diag([1, 1, 1]) * mm2, np.diag([4, 1, 1]) * mm2])
    )
    np.testing.assert_allclose(mean, [0.001, 0, 0], atol=1e-9)
    assert covariance[0, 0] == pytest.approx(0.8 * mm2 * 5 / 3)
    # Nine consistent observations and one 50 sigma off: the outlier gets no weight.
    positions = np.vstack([np.random.default_rng(2).normal(0, 0.001, (9, 3)), [[0.05, 0, 0]]])
    mean, _ = robust_mean(positions, np.array([np.eye(3) * mm2] * 10))
    np.testing.assert_allclose(mean, positions[:9].mean(axis=0), atol=1e-9)


def test_shape_distance_ignores_depth_along_the_view_and_partial_lines():
    line = np.array([[0.0, 0.0, 1.0], [0.05, 0.0, 1.0], [0.1, 0.0, 1.0]])
    assert shape_distance(line, line + [0, 0.03, 0]) == pytest.approx(0.03)
    assert shape_distance(line, line + [0, 0, 0.04], view=np.array([0, 0, 1.0])) == pytest.approx(0.0)
    assert shape_distance(line[:2], line) == pytest.approx(0.0)  # cut off at the border: part of the whole


def test_boxes_apart_decides_many_pairs_as_the_box_test_of_each():
    # One line against many, each pair across its own view: True exactly where the pair's boxes, worked out one
    # pair at a time with the projection matrix, lie the distance apart, and then the full median distance agrees.
    rng = np.random.default_rng(11)
    for _ in range(40):
        line = np.cumsum(rng.normal(0, 0.01, (int(rng.integers(1, 9)), 3)), axis=0)
        others = [
            None
            if rng.random() < 0.1
            else np.cumsum(rng.normal(0, 0.01, (int(rng.integers(1, 9)), 3)), axis=0) + rng.normal(0, 0.03, 3)
            for _ in range(int(rng.integers(1, 12)))
        ]
        views = rng.normal(size=(len(others), 3))
        distance = float(rng.uniform(0.002, 0.03))
        apart = boxes_apart(line, others, views=views, distance=distance)
        for other, view, said in zip(others, views, apart, strict=True):
            if other is None:
                assert not said
                continue
            across = np.eye(3) - np.outer(view, view) / (view @ view)
            gap = np.maximum(
                (other @ across).min(0) - (line @ across).max(0), (line @ across).min(0) - (other @ across).max(0)
            )
            assert said == (np.linalg.norm(np.maximum(gap, 0)) >= distance)
            assert not said or shape_distance(line, other, view=view) >= distance


def test_median_is_numpys_exactly():
    rng = np.random.default_rng(7)
    for shape in [(1,), (2,), (7,), (8, 3), (5, 3), (4000,), (3001,)]:
        values = rng.normal(size=shape)
        values[1:3] = values[0]  # ties
        for typed in (values, values.astype(np.float32)):
            expected = np.median(typed, axis=0)
            assert np.array_equal(median(typed), expected) and median(typed).dtype == expected.dtype


def test_fusion_merges_one_crack_and_keeps_a_parallel_neighbour_apart():
    line = np.array([[-0.03, 0.0, 1.0], [0.0, 0.0, 1.0], [0.03, 0.0, 1.0]])
    neighbour = line + [0.0, 0.03, 0.0]  # 30 mm away: inside the 150 mm gate, outside the 15 mm shape gate
    observations = [
        seen([0, 0, 1], line=line),
        seen([0, 0.03, 1], line=neighbour),
        seen([0.001, 0, 1], line=line + [0.001, 0, 0]),
        seen([0.001, 0.03, 1], line=neighbour + [0.001, 0, 0]),
        seen([0.0, 0.0, 1.3], line=line + [0, 0, 0.3]),  # the first crack at a wrong depth (along the view)
        seen([0, 0, 1], line=line, kind="scratch"),
    ]
    found = fuse_cracks(observations, frames=[0, 0, 1, 1, 2, 2])
    assert [f.members for f in found] == [[0, 2, 4], [1, 3], [5]]
    # The wrong depth joined its crack (along the ray) but the robust mean left it out.
    np.testing.assert_allclose(found[0].position, [0.0005, 0, 1], atol=1e-6)
    assert found[0].width_mean_m == pytest.approx(0.0015) and found[0].length_m == pytest.approx(0.05)
    # A wider shape gate merges the neighbours, where the frames allow it.
    wide = fuse_cracks(observations[:4], frames=[0, 1, 2, 3], shape_gate_m=0.05)
    assert len(wide) == 1


def test_a_crack_broken_at_the_image_border_is_one_finding_but_two_cracks_in_one_frame_stay_two():
    # A 120 mm crack along x: whole in frame 0; in frame 1, cut by the border, the detector gave two stretches
    # of it (x -60..-10 mm and 0..20 mm): one finding.
    def along_x(x0, x1, y=0.0):
        xs = np.linspace(x0, x1, 9)
        return np.column_stack([xs, np.full(9, y), np.ones(9)])

    whole = seen([0, 0, 1], line=along_x(-0.06, 0.06), length=0.12)
    first = seen([-0.035, 0, 1], line=along_x(-0.06, -0.01), truncated=True, length=0.05)
    second = seen([0.01, 0, 1], line=along_x(0.0, 0.02), truncated=True, length=0.02)
    found = fuse_cracks([whole, first, second], frames=[0, 1, 1])
    assert [f.members for f in found] == [[0, 1, 2]]
    assert found[0].length_m == pytest.approx(0.12)  # the whole view's: the border-cut ones do not set it
    # The same two stretches seen whole, away from the border, are two detections the detector kept apart.
    apart = [whole, replace(first, truncated=False), replace(second, truncated=False)]
    assert len(fuse_cracks(apart, frames=[0, 1, 1])) == 2
    # Two stretches of one frame that overlap along the line are not pieces of it (one place seen twice).
    overlapping = replace(second, polyline=along_x(-0.03, 0.0), position=np.array([-0.015, 0, 1]))
    assert len(fuse_cracks([whole, first, overlapping], frames=[0, 1, 1])) == 2
    # A parallel neighbour 20 mm off the line, in the border-cut frame, stays apart.
    neighbour = replace(second, polyline=along_x(0.0, 0.02, y=0.02), position=np.array([0.01, 0.02, 1]))
    assert len(fuse_cracks([whole, first, neighbour], frames=[0, 1, 1])) == 2


def test_findings_that_drift_together_are_reassociated():
    # Two observation streams of a 300 mm crack start 200 mm apart (two findings), then walk towards each other;
    # once the findings are within the gate and their lines overlap, they become one.
    xs = [-0.1, 0.1, -0.06, 0.06, -0.02, 0.02]
    line = np.column_stack([np.linspace(-0.15, 0.15, 11), np.zeros(11), np.ones(11)])
    observations = [seen([x, 0, 1], line=line + [x, 0, 0]) for x in xs]
    found = fuse_cracks(observations, frames=list(range(len(xs))))
    assert len(found) == 1 and found[0].members == list(range(len(xs)))


def test_fusion_refuses_acis_observations():
    plain = replace(seen([0, 0, 1]), covariance=None)
    with pytest.raises(ParameterError, match="needs locate_crack"):
        fuse_cracks([plain])


# --- structure ------------------------------------------------------------------------------------


def test_tsdf_fuses_a_wall_into_its_surface_and_keeps_memory_bounded():
    from iiw.pipelines.geometry.structure import TsdfVolume

    camera = CameraModel(fx=100.0, fy=100.0, cx=39.5, cy=29.5, width=80, height=60)
    depth = np.full((60, 80), 1.234, np.float32)  # a wall 1.234 m ahead
    colour = np.full((60, 80, 3), (10, 200, 30), np.uint8)
    volume = TsdfVolume(voxel_m=0.02, stride=2)
    for shift in (0.0, 0.05, 0.1):
        pose = np.eye(4)
        pose[0, 3] = shift  # moving sideways along the wall
        volume.add(depth, colour, camera=camera, camera_to_world=pose)
    points = volume.points()
    assert len(points) > 500
    np.testing.assert_allclose(points[:, 2], 1.234, atol=1e-5)  # the measured surface, not voxel centres
    assert np.all(volume.colours() == (10, 200, 30))
    # A 3 m sweep along the wall with room for 3000 voxels: the volume never grows beyond that.
    bounded = TsdfVolume(voxel_m=0.02, stride=2, max_voxels=3000)
    for shift in np.linspace(0, 3.0, 12):
        pose = np.eye(4)
        pose[0, 3] = shift
        bounded.add(depth, colour, camera=camera, camera_to_world=pose)
        assert len(bounded) <= 3000
    # The most recent view is kept whole, the first views are forgotten.
    assert bounded.points()[:, 0].max() > 3.0 and bounded.points()[:, 0].min() > 1.0


def test_structure_model_is_loaded_and_registered(tmp_path):
    import trimesh

    from iiw.pipelines.errors import RecordingError
    from iiw.pipelines.recordings.structure_model import load_structure_model

    box = trimesh.creation.box(extents=(1000.0, 2000.0, 10.0))  # millimetres
    box.export(tmp_path / "panel.stl")
    box.export(tmp_path / "panel.glb")
    placed = np.eye(4)
    placed[:3, :3] = rotation_about("z", 90)
    placed[:3, 3] = [1.0, 0.0, 1.0]
    for name in ("panel.stl", "panel.glb"):
        model = load_structure_model(tmp_path / name, model_to_world=placed, metres_per_unit=0.001)
        assert model.faces.shape == (12, 3)
        # 1 m along x becomes 1 m along y after the quarter turn; then moved to (1, 0, 1).
        np.testing.assert_allclose(model.vertices.min(axis=0), [0.0, -0.5, 0.995], atol=1e-6)
        np.testing.assert_allclose(model.vertices.max(axis=0), [2.0, 0.5, 1.005], atol=1e-6)
    (tmp_path / "broken.obj").write_text("v 0 0\nf 1 2 3 4 5\n")
    with pytest.raises(RecordingError, match="broken.obj"):
        load_structure_model(tmp_path / "broken.obj")
    with pytest.raises(RecordingError, match="does not exist"):
        load_structure_model(tmp_path / "missing.stl")


def test_tum_reader_interpolates_poses_with_a_clock_offset(tmp_path):
    from iiw.pipelines.recordings import open_recording
    from iiw.pipelines.recordings.writers import write_tum
    from iiw.pipelines.sample import generate_flight

    flight = generate_flight(trajectory="line", seed=0, frames=3)
    frames = list(flight.frames())
    folder = write_tum(tmp_path / "tum", camera=flight.camera, frames=frames, ground_truth=None)
    camera_poses = [f.camera_to_world(flight.camera) for f in frames]
    # The pose clock runs 0.05 s ahead: image 0 (t = 0) takes the pose halfway between samples 0 and 1.
    shifted = list(open_recording(folder, pose_time_offset_s=0.05).frames())
    np.testing.assert_allclose(
        shifted[0].body_to_world[:3, 3], (camera_poses[0][:3, 3] + camera_poses[1][:3, 3]) / 2, atol=1e-6
    )
    halfway = slerp(matrix_to_quaternion(camera_poses[0][:3, :3]), matrix_to_quaternion(camera_poses[1][:3, :3]), 0.5)
    np.testing.assert_allclose(shifted[0].body_to_world[:3, :3], quaternion_to_matrix(halfway), atol=1e-6)
    unshifted = list(open_recording(folder).frames())
    np.testing.assert_allclose(unshifted[1].body_to_world, camera_poses[1], atol=1e-6)
