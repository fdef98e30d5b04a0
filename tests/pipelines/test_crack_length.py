"""Crack length across observations and at rivets, and the sample renderer beyond the panel's edge."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from iiw.pipelines.fusion.lengths import consistent_length
from iiw.pipelines.fusion.multiview import fuse_cracks
from iiw.pipelines.geometry.backproject import Observation
from iiw.pipelines.geometry.sizing import polyline_length, trim_end_hooks
from iiw.pipelines.sample.camera import SAMPLE_CAMERA
from iiw.pipelines.sample.panel import PANEL_X, TEXTURE_HEIGHT, TEXTURE_WIDTH, Y_MAX
from iiw.pipelines.sample.render import BACKGROUND_RGB, render_colour, render_depth


def seen(x: float, *, length: float, truncated: bool = False) -> Observation:
    position = np.array([x, 0.0, 1.0])
    line = np.array([position - [length / 2, 0, 0], position + [length / 2, 0, 0]])
    return Observation(
        position=position,
        camera_position=np.array([x, 0.0, 0.0]),
        depth_m=1.0,
        kind="crack",
        confidence=0.5,
        length_m=length,
        truncated=truncated,
        covariance=np.eye(3) * 1e-6,
        polyline=line,
        width_max_m=0.002,
        width_mean_m=0.001,
    )


def test_consistent_length_is_the_median_of_the_views_that_agree_by_hand():
    # Median 44 mm; MAD 2 mm, so sigma = 1.4826 * 2 = 2.97 mm and the views within 44 -+ 8.9 mm are 40, 42, 44,
    # 45 (100, a merge with something else, is not): their median 43 mm, not the longest; their deviations from
    # it 3, 1, 1, 2 mm give MAD 1.5 mm, a spread of 1.4826 * 1.5 = 2.22 mm.
    fused = consistent_length([0.040, 0.042, 0.044, 0.045, 0.100])
    assert fused.length_m == pytest.approx(0.043)
    assert fused.sigma_m == pytest.approx(1.4826 * 0.0015)
    # A view that lost much of the crack is an outlier too: median 45 mm, MAD 1 mm, so 45 -+ 4.4 mm leaves 30 mm
    # out, and the median of the rest is 45.5 mm.
    assert consistent_length([0.030, 0.044, 0.045, 0.046, 0.047]).length_m == pytest.approx(0.0455)
    # Equal lengths: the spread floor (3 % of 30 mm, 0.9 mm, limit 32.7 mm) keeps a 32 mm view, not a 33 mm one;
    # the spread is then the floor, 3 % of the median.
    kept = consistent_length([0.030, 0.030, 0.030, 0.032])
    assert kept.length_m == pytest.approx(0.030) and kept.sigma_m == pytest.approx(0.03 * 0.030)
    assert consistent_length([0.030, 0.030, 0.030, 0.033]).length_m == pytest.approx(0.030)
    # One view: its length, with no spread to tell its uncertainty.
    single = consistent_length([None, 0.02])
    assert single.length_m == pytest.approx(0.02) and single.sigma_m is None
    assert consistent_length([None]) is None


def test_a_crack_seen_in_views_of_different_lengths_gets_the_median_not_the_longest():
    # Seven views of one crack of about 50 mm, their ends a little off each way (46-54 mm).
    lengths = [0.046, 0.054, 0.049, 0.051, 0.048, 0.052, 0.050]
    found = fuse_cracks([seen(0.0005 * k, length=v) for k, v in enumerate(lengths)], frames=range(len(lengths)))
    assert len(found) == 1
    assert found[0].length_m == pytest.approx(0.050)
    # Deviations from 50 mm: 4, 4, 1, 1, 2, 2, 0 mm: MAD 2 mm.
    assert found[0].length_sigma_m == pytest.approx(1.4826 * 0.002)


def test_fused_length_leaves_out_border_cut_views_and_merges():
    observations = [
        seen(0.0, length=0.040),
        seen(0.001, length=0.044),
        seen(0.002, length=0.020, truncated=True),  # cut by the image border: joins, but does not set the length
        seen(0.001, length=0.130),  # the detector merged the crack with a seam in this view
    ]
    found = fuse_cracks(observations, frames=[0, 1, 2, 3])
    assert [f.members for f in found] == [[0, 1, 2, 3]]
    # Whole views 40, 44, 130 mm: median 44, MAD 4, limits 44 -+ 3 * 1.4826 * 4 = 26.2..61.8 mm, so the median
    # of 40 and 44 mm: 42 mm, give or take 1.4826 * 2 mm.
    assert found[0].length_m == pytest.approx(0.042)
    assert found[0].length_sigma_m == pytest.approx(1.4826 * 0.002)


def test_a_hook_at_an_end_is_cut_and_a_zig_zag_is_not():
    straight = np.column_stack([np.arange(0.0, 41.0, 2.0), np.zeros(21)])  # 40 px along +x
    # The mask runs on into a rivet's groove: 6 px turning 100 degrees off the crack's heading.
    turn = np.radians(100.0)
    hook = straight[-1] + np.outer(np.arange(2.0, 7.0, 2.0), [np.cos(turn), np.sin(turn)])
    trimmed = trim_end_hooks(np.vstack([straight, hook]))
    np.testing.assert_allclose(trimmed, straight)
    # Both ends hooked: both cut.
    twice = np.vstack([hook[::-1] - straight[-1] + [0.0, 0.0], straight, hook])
    twice[: len(hook)] = straight[0] - (hook[::-1] - straight[-1])
    np.testing.assert_allclose(trim_end_hooks(twice), straight)
    # A crack's zig-zag: 4 px steps alternating 30 degrees either side of +x; nothing is cut.
    angles = np.radians(np.where(np.arange(12) % 2 == 0, 30.0, -30.0))
    zigzag = np.vstack([[0.0, 0.0], np.cumsum(4.0 * np.column_stack([np.cos(angles), np.sin(angles)]), axis=0)])
    kept = trim_end_hooks(zigzag)
    assert polyline_length(kept) == pytest.approx(48.0)


def test_the_renderer_shows_background_and_no_depth_beyond_the_panel():
    # The camera 1 m in front of the panel's +y edge: its x axis runs along -y, so the left half of the image
    # looks past the edge.
    camera_position = np.array([PANEL_X - 1.0, Y_MAX, 1.0])
    body_to_world = np.eye(4)
    body_to_world[:3, 3] = camera_position - SAMPLE_CAMERA.camera_to_body[:3, 3]
    camera_to_world = body_to_world @ SAMPLE_CAMERA.camera_to_body
    depth = render_depth(SAMPLE_CAMERA, camera_to_world)
    colour = render_colour(np.full((TEXTURE_HEIGHT, TEXTURE_WIDTH, 3), 200, np.uint8), SAMPLE_CAMERA, camera_to_world)
    column = int(SAMPLE_CAMERA.cx)
    np.testing.assert_allclose(depth[:, column + 5 :], 1.0, atol=1e-5)  # on the panel, face on: depth = standoff
    assert np.all(depth[:, : column - 5] == 0.0)
    assert np.all(colour[:, : column - 5] == BACKGROUND_RGB)
    assert np.all(colour[:, column + 5 :] == 200)


def test_a_rivet_crack_s_length_comes_from_the_views_that_found_its_rivet():
    # Views that found the rivet measure from its rim (27, 27.5 mm); those that missed it measure across the
    # rivet (31, 32 mm). The median of the rivet views: 27.25 mm.
    def view(x, length, rivet_ends):
        return replace(seen(x, length=length), rivet_ends=rivet_ends)

    views = [view(0.0, 0.027, 1), view(0.001, 0.0275, 1), view(0.002, 0.031, 0), view(0.003, 0.032, 0)]
    assert fuse_cracks(views, frames=[0, 1, 2, 3])[0].length_m == pytest.approx(0.02725)
    # One view of five finding a rim (a stray one at a free end) does not choose the length: all views do
    # (27, 30.5, 31, 31.5, 32 mm; median 31 mm, sigma max(1.4826 x 0.5, 3 % of 31) = 0.93 mm, limits 28.2..33.8 mm),
    # and the median of the four within them is 31.25 mm.
    views = [view(0.0, 0.027, 1), *(view(0.001 * k, 0.030 + 0.0005 * k, 0) for k in range(1, 5))]
    assert fuse_cracks(views, frames=[0, 1, 2, 3, 4])[0].length_m == pytest.approx(0.03125)
