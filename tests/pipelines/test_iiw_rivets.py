"""Rivet finding of the IIW detector: circles drawn at known sub-pixel centres are found there, and nothing
circular is made of straight lines; regions of interest are the clipped squares around the centres."""

from __future__ import annotations

import cv2
import numpy as np

from iiw.pipelines import registry
from iiw.pipelines.detect.iiw.detector import IIWParams, find_image_rivets
from iiw.pipelines.detect.iiw.rivets import Rivet, fit_circles, regions_of_interest

CENTRES = [(60.25, 50.5, 8.0), (150.0, 100.75, 6.0), (240.5, 150.25, 10.0), (80.75, 150.0, 5.0)]


def _drawn_heads(shape=(200, 300), *, noise=2.0, seed=1) -> np.ndarray:
    """Dark discs (rivet heads on bright paint) drawn antialiased with 1/16 px precision, slight blur and noise."""
    image = np.full(shape, 150, np.uint8)
    for x, y, r in CENTRES:
        cv2.circle(image, (round(x * 16), round(y * 16)), round(r * 16), 90, -1, cv2.LINE_AA, 4)
    grey = cv2.GaussianBlur(image.astype(np.float32), (0, 0), 0.7)
    grey += np.random.default_rng(seed).normal(0.0, noise, shape).astype(np.float32)
    return np.clip(np.rint(grey), 0, 255).astype(np.uint8)


def test_rivet_centres_on_drawn_circles_are_the_drawn_centres():
    found = find_image_rivets(_drawn_heads())
    assert len(found) == len(CENTRES)
    for x, y, r in CENTRES:
        nearest = min(found, key=lambda f: np.hypot(f.x - x, f.y - y))
        assert np.hypot(nearest.x - x, nearest.y - y) < 0.3, (nearest, x, y)
        assert abs(nearest.radius - r) < 1.0


def test_colour_and_grey_agree_and_a_sweep_finds_the_same_rivets():
    grey = _drawn_heads()
    colour = np.dstack([grey] * 3)
    a, b = find_image_rivets(grey), find_image_rivets(colour)
    assert [(round(r.x, 3), round(r.y, 3)) for r in a] == [(round(r.x, 3), round(r.y, 3)) for r in b]
    sweep = np.stack([_drawn_heads(seed=s) for s in range(4)])
    assert len(find_image_rivets(sweep)) == len(CENTRES)


def test_straight_lines_and_blank_images_have_no_rivets():
    image = np.full((120, 200), 150, np.uint8)
    cv2.line(image, (10, 30), (190, 40), 80, 2)
    cv2.line(image, (20, 100), (180, 70), 80, 3)
    assert find_image_rivets(image) == []
    assert find_image_rivets(np.zeros((50, 60), np.uint8)) == []
    # The arc-fit limit is what lets a circle through: at 0.05 px even the drawn heads fail.
    assert find_image_rivets(_drawn_heads(), IIWParams(max_arc_fit_error_px=0.05)) == []


def test_the_circle_fit_recovers_a_sampled_circle_exactly():
    labels = np.zeros((100, 100), np.int32)
    theta = np.linspace(0, 2 * np.pi, 400)
    xs, ys = np.rint(50.0 + 20.0 * np.cos(theta)).astype(int), np.rint(40.0 + 20.0 * np.sin(theta)).astype(int)
    labels[ys, xs] = 1
    arcs = fit_circles(labels, 1)
    assert abs(arcs.x[0] - 50.0) < 0.05 and abs(arcs.y[0] - 40.0) < 0.05 and abs(arcs.radius[0] - 20.0) < 0.1
    assert arcs.error[0] < 0.5


def test_regions_of_interest_are_squares_of_plus_minus_the_offset_clipped_to_the_image():
    region = regions_of_interest(
        [Rivet(10.0, 20.0, 3.0, 1, 10), Rivet(95.0, 45.0, 3.0, 1, 10)], (50, 100), offset_px=15
    )
    expected = np.zeros((50, 100), bool)
    expected[5:36, 0:26] = True
    expected[30:50, 80:100] = True
    assert np.array_equal(region, expected)


def test_the_registered_detector_returns_the_rivets_it_searched_around_whatever_its_scope():
    image = _drawn_heads()
    for scope in ("rivets", "image"):
        rivets = registry.get("detector", "iiw").run(image, {"scope": scope}).rivets
        assert len(rivets) == len(CENTRES), scope
        for x, y, r in CENTRES:
            nearest = min(rivets, key=lambda f: np.hypot(f.x - x, f.y - y))
            assert np.hypot(nearest.x - x, nearest.y - y) < 0.3 and abs(nearest.radius - r) < 1.0, (scope, nearest)
