"""Stereo depth (pipelines.geometry.stereo): the Middlebury 2003 Cones pair against its ground-truth disparity,
and rendered sample stereo pairs against the rendered depth, including a rig that needs real rectification."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.frames import StereoCalibration
from iiw.pipelines.geometry.poses import rotation_about
from iiw.pipelines.geometry.stereo import StereoParams, depth_from_disparity, disparity, stereo_depth
from iiw.pipelines.sample import generate_flight
from iiw.pipelines.sample.options import RenderOptions
from iiw.pipelines.sample.render import render_colour, render_depth
from tests.conftest import shared_data


def _rgb(path) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)


@pytest.mark.shared_data
@pytest.mark.parametrize("matcher, block, coverage, bad", [("sgbm", 5, 0.75, 0.10), ("bm", 9, 0.65, 0.06)])
def test_middlebury_cones_disparity(matcher, block, coverage, bad):
    folder = shared_data("middlebury2003_cones")
    left, right = _rgb(folder / "im2.png"), _rgb(folder / "im6.png")
    truth = cv2.imread(str(folder / "disp2.png"), cv2.IMREAD_UNCHANGED).astype(np.float32) / 4.0  # quarter pixels
    found = disparity(left, right, params=StereoParams(matcher=matcher, block_size_px=block, disparities_px=64))
    known = truth > 0
    matched = known & np.isfinite(found)
    error = np.abs(found[matched] - truth[matched])
    assert matched.sum() / known.sum() >= coverage
    assert np.mean(error > 1.0) <= bad  # Middlebury's bad-pixel rate at 1 px
    assert np.median(error) < 0.5


def test_depth_from_disparity_by_hand():
    d = np.array([[60.0, 30.0], [np.nan, 0.0]], np.float32)
    # z = f B / d = 600 * 0.1 / d
    np.testing.assert_allclose(depth_from_disparity(d, focal_px=600.0, baseline_m=0.1), [[1.0, 2.0], [0.0, 0.0]])


@pytest.fixture(scope="module")
def stereo_frame():
    flight = generate_flight(
        trajectory="line", seed=3, frames=2, options=RenderOptions(stereo_baseline_m=0.095, depth=False)
    )
    frame = next(iter(flight.frames()))
    return flight, frame


def test_rendered_sample_pair_gives_the_panel_depth(stereo_frame):
    flight, frame = stereo_frame
    assert frame.depth is None and frame.right.shape == frame.colour.shape
    truth = render_depth(flight.camera, frame.camera_to_world(flight.camera))
    depth = stereo_depth(frame.colour, right=frame.right, camera=flight.camera)
    valid = depth > 0
    error = np.abs(depth[valid] - truth[valid])
    assert valid.mean() > 0.02  # block matching keeps the textured parts: rivets, seams, defects
    assert np.median(error) < 0.004
    assert np.mean(error < 0.02) > 0.9


def test_a_rotated_right_camera_is_rectified(stereo_frame):
    flight, frame = stereo_frame
    # The right camera toed in by 2 degrees about its y axis and rolled 1 degree: rows no longer match.
    right_from_left = np.eye(4)
    right_from_left[:3, :3] = rotation_about("y", -2.0) @ rotation_about("z", 1.0)
    right_from_left[:3, 3] = right_from_left[:3, :3] @ np.array([-0.095, 0.0, 0.0])
    c = flight.camera
    camera = replace(
        c,
        right=StereoCalibration(fx=c.fx, fy=c.fy, cx=c.cx, cy=c.cy, baseline_m=0.095, right_from_left=right_from_left),
    )
    left_to_world = frame.camera_to_world(camera)
    right_image = render_colour(flight.texture, camera, left_to_world @ np.linalg.inv(right_from_left))
    truth = render_depth(camera, left_to_world)
    depth = stereo_depth(frame.colour, right=right_image, camera=camera)
    valid = depth > 0
    assert valid.mean() > 0.01
    assert np.median(np.abs(depth[valid] - truth[valid])) < 0.006
    # Without rectification (the ideal rig assumed) the same pair matches far worse.
    naive = stereo_depth(frame.colour, right=right_image, camera=c)
    naive_valid = naive > 0
    assert not naive_valid.any() or np.median(np.abs(naive[naive_valid] - truth[naive_valid])) > 0.02


def test_bad_stereo_input_is_named(stereo_frame):
    flight, frame = stereo_frame
    with pytest.raises(ParameterError, match="stereo images must both be"):
        stereo_depth(frame.colour, right=frame.right[:100], camera=flight.camera)
    with pytest.raises(ParameterError, match="no stereo calibration"):
        stereo_depth(frame.colour, right=frame.right, camera=replace(flight.camera, right=None))
    with pytest.raises(ValueError, match="multiple of 16"):
        StereoParams(disparities_px=100)
