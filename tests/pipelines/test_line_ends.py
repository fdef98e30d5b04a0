"""A crack line's ends found in the image: the rim of the rivet it starts from, and its visible tip."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from iiw.pipelines.detect.types import Detection
from iiw.pipelines.geometry.backproject import locate_crack
from iiw.pipelines.geometry.line_ends import refine_ends, rivet_at_end, window_brightness
from iiw.pipelines.geometry.sizing import polyline_length
from iiw.pipelines.sample.camera import SAMPLE_CAMERA
from iiw.pipelines.sample.layout import CRACK_COLOUR, RIVET_RADIUS_MM, Defect, PanelLayout
from iiw.pipelines.sample.panel import PANEL_X, panel_to_world
from iiw.pipelines.sample.render import panel_homography, render_colour, render_depth
from iiw.pipelines.sample.texture import PAINT_COLOUR, paint_panel

# A dome head lit from above is brighter than the paint around it; its rim is a dark groove.
PAINT, CRACK, RIM, HEAD = 170.0, 40.0, 70.0, 205.0
OVERSAMPLE = 8
BLUR_SIGMA_PX = 0.7


def painted(shape, strokes) -> np.ndarray:
    """(H, W) float32 grey image: paint with `strokes` (functions of oversampled x, y in pixels returning a
    grey value or NaN where they do not paint) drawn in order, averaged down and blurred like a lens."""
    height, width = shape
    ys, xs = np.mgrid[0 : height * OVERSAMPLE, 0 : width * OVERSAMPLE].astype(np.float64)
    xs, ys = (xs + 0.5) / OVERSAMPLE - 0.5, (ys + 0.5) / OVERSAMPLE - 0.5
    fine = np.full(xs.shape, PAINT)
    for stroke in strokes:
        value = stroke(xs, ys)
        fine = np.where(np.isnan(value), fine, value)
    image = cv2.resize(fine.astype(np.float32), (width, height), interpolation=cv2.INTER_AREA)
    return cv2.GaussianBlur(image, (0, 0), BLUR_SIGMA_PX)


def bar(start, end, *, width_px: float):
    """A dark straight crack with square ends from `start` to `end` (x, y pixels)."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    length = np.linalg.norm(end - start)
    along_unit = (end - start) / length

    def stroke(xs, ys):
        dx, dy = xs - start[0], ys - start[1]
        along = dx * along_unit[0] + dy * along_unit[1]
        across = -dx * along_unit[1] + dy * along_unit[0]
        return np.where((along >= 0) & (along <= length) & (np.abs(across) <= width_px / 2), CRACK, np.nan)

    return stroke


def rivet(centre, *, radius_px: float, rim_px: float):
    """A rivet head: a bright disc inside a dark rim rim_px wide ending at radius_px."""

    def stroke(xs, ys):
        rho = np.hypot(xs - centre[0], ys - centre[1])
        return np.where(rho <= radius_px - rim_px, HEAD, np.where(rho <= radius_px, RIM, np.nan))

    return stroke


def points(start, end, step_px=1.0) -> np.ndarray:
    start, end = np.asarray(start, float), np.asarray(end, float)
    count = int(np.ceil(np.linalg.norm(end - start) / step_px)) + 1
    return start + np.linspace(0.0, 1.0, count)[:, None] * (end - start)


@pytest.mark.parametrize("mask_end_x", [55.0, 62.5])
def test_a_free_end_moves_to_the_crack_s_tip_whether_the_mask_stops_short_or_runs_on(mask_end_x):
    # The crack ends at x = 60.3; the detector's line stopped 5.3 px short of it, or ran 2.2 px past it.
    image = painted((40, 90), [bar((20.0, 20.0), (60.3, 20.0), width_px=1.5)])
    line, rivets = refine_ends(
        points((22.0, 20.0), (mask_end_x, 20.0)), image, radius_px=np.zeros(2), min_contrast=0.03, side_px=3.0
    )
    assert rivets == []
    # A square end blurred by a symmetric lens keeps half the crack's contrast exactly at the end.
    assert line[-1] == pytest.approx([60.3, 20.0], abs=0.3)
    assert line[0] == pytest.approx([20.0, 20.0], abs=0.3)


def test_a_tip_is_not_moved_past_a_gap_of_a_pixel_or_two_noise_dips_are_ignored():
    rng = np.random.default_rng(4)
    image = painted((40, 90), [bar((20.0, 20.0), (60.0, 20.0), width_px=1.5)])
    noisy = (image + rng.normal(0.0, 3.0, image.shape)).astype(np.float32)
    line, _ = refine_ends(
        points((21.0, 20.0), (59.0, 20.0)), noisy, radius_px=np.zeros(2), min_contrast=0.03, side_px=3.0
    )
    assert polyline_length(line) == pytest.approx(40.0, abs=0.8)


@pytest.mark.parametrize("radius_px", [1.9, 4.0])  # a 3.2 mm rivet at 1 m and at 0.5 m through a 600 px lens
def test_a_line_that_runs_over_a_rivet_is_cut_where_the_crack_leaves_the_rim(radius_px):
    centre = np.array([30.0, 30.0])
    heading = np.array([np.cos(np.radians(-35.0)), np.sin(np.radians(-35.0))])
    rim_exit = centre + radius_px * heading
    tip = rim_exit + 30.0 * heading
    image = painted(
        (60, 90),
        [
            rivet(centre, radius_px=radius_px, rim_px=0.5),
            rivet(centre + [0.0, 25.0], radius_px=radius_px, rim_px=0.5),
            bar(rim_exit, tip, width_px=1.2),
        ],
    )
    # The mask ran on across the head to its far rim.
    line = points(centre - radius_px * heading, tip)
    refined, rivets = refine_ends(
        line, image, radius_px=np.array([radius_px, radius_px]), min_contrast=0.03, side_px=2.5
    )
    assert len(rivets) == 1
    assert [rivets[0].x, rivets[0].y] == pytest.approx(centre, abs=0.6)
    assert refined[0] == pytest.approx(rim_exit, abs=0.6)
    assert refined[-1] == pytest.approx(tip, abs=0.4)
    assert polyline_length(refined) == pytest.approx(30.0, abs=1.0)


def test_no_rivet_is_found_at_a_crack_end_on_paint_nor_at_one_beside_a_rivet():
    image = painted(
        (60, 90), [rivet((30.0, 30.0), radius_px=2.0, rim_px=0.8), bar((40.0, 30.0), (80.0, 30.0), width_px=1.2)]
    )
    # The crack's left end is 8 px from the rivet's centre: past its rim and the search margin.
    brightness = window_brightness(image)
    found = [
        rivet_at_end(image, np.array(end), radius_px=2.0, min_contrast=0.03, brightness=brightness)
        for end in ([40.0, 30.0], [80.0, 30.0], [30.5, 31.0])
    ]
    assert found[0] is None and found[1] is None and found[2] is not None


@pytest.mark.parametrize("standoff_m", [0.5, 1.0])
def test_a_rendered_rivet_crack_is_measured_from_the_rim_not_from_across_the_rivet(standoff_m):
    # One rivet and a straight 30 mm crack leaving it at the groove's outer edge, painted by the sample
    # generator and seen square-on; the detection's mask runs over the whole rivet, as detectors' masks do.
    centre_mm = np.array([1500.0, 650.0])
    heading = np.array([np.cos(np.radians(60.0)), -np.sin(np.radians(60.0))])
    start = centre_mm + (RIVET_RADIUS_MM + 0.6) * heading
    crack = Defect("crack", np.vstack([start, start + 30.0 * heading]), 1.5, True, CRACK_COLOUR)
    layout = PanelLayout(rivets_mm=centre_mm[None], seams_mm=(), defects=(crack,))
    texture = paint_panel(layout, np.random.default_rng(3))
    camera = SAMPLE_CAMERA
    body = np.eye(4)
    body[:3, 3] = [PANEL_X - standoff_m - 0.13, *panel_to_world(centre_mm + 15.0 * heading)[0, 1:]]
    camera_to_world = body @ camera.camera_to_body
    image = render_colour(texture, camera, camera_to_world)
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(float)
    dark = grey < (PAINT_COLOUR[0] + CRACK_COLOUR[0]) / 2
    homography = panel_homography(camera, camera_to_world)
    u, v = cv2.perspectiveTransform(centre_mm.reshape(1, 1, 2), homography)[0, 0]
    rows, cols = np.mgrid[: grey.shape[0], : grey.shape[1]]
    radius_px = (RIVET_RADIUS_MM + 0.6) / 1000 * camera.fx / standoff_m
    mask = cv2.dilate(dark.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    mask |= np.hypot(cols - u, rows - v) <= radius_px
    mask_rows, mask_cols = np.nonzero(mask)
    y0, y1, x0, x1 = mask_rows.min(), mask_rows.max() + 1, mask_cols.min(), mask_cols.max() + 1
    detection = Detection(kind="crack", confidence=1.0, bbox=(x0, y0, x1, y1), mask=mask[y0:y1, x0:x1])
    depth = render_depth(camera, camera_to_world)

    from_mask = locate_crack(detection, depth=depth, camera=camera, body_to_world=body)
    from_image = locate_crack(detection, depth=depth, camera=camera, body_to_world=body, image=image)
    assert from_mask.length_m * 1000 > 31.0  # measured across the rivet
    assert from_image.length_m * 1000 == pytest.approx(30.0, rel=0.05)
    # The crack's midpoint, 15 mm from where it leaves the rim.
    np.testing.assert_allclose(from_image.position, panel_to_world(start + 15.0 * heading)[0], atol=0.002)
    # Its width is the crack's, not the rivet's.
    assert from_image.width_max_m < from_mask.width_max_m
