"""Thinning a structure cloud to the 3D scene's point budget: checked against voxel means computed here, point by
point, with a dictionary."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest

from iiw.pipelines.geometry.thinning import thin_points


def wavy_panel(count: int, *, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """`count` points scattered over a gently curved 2 m x 0.5 m panel, with random colours."""
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(0, 2.0, count), rng.uniform(0, 0.5, count)
    points = np.column_stack([x, y, 0.02 * np.sin(3 * x)]).astype(np.float32)
    return points, rng.integers(0, 256, size=(count, 3), dtype=np.uint8)


def voxel_means(points: np.ndarray, colours: np.ndarray, voxel: float) -> dict[tuple[int, int, int], tuple]:
    """Voxel (aligned on the cloud's minimum corner) -> (mean point, mean colour rounded), one point at a time."""
    origin = points.min(axis=0).astype(np.float64)
    members = defaultdict(list)
    for point, colour in zip(points.astype(np.float64), colours, strict=True):
        key = tuple(int(v) for v in np.floor((point - origin) / voxel))
        members[key].append((point, colour.astype(np.float64)))
    return {
        key: (np.mean([p for p, _ in group], axis=0), np.rint(np.mean([c for _, c in group], axis=0)))
        for key, group in members.items()
    }


def test_a_cloud_within_budget_comes_back_whole():
    points, colours = wavy_panel(1_000, seed=1)
    thinned = thin_points(points, colours, max_points=1_000)
    assert thinned.voxel_m is None
    np.testing.assert_array_equal(thinned.points, points)
    np.testing.assert_array_equal(thinned.colours, colours)


def test_each_point_is_the_mean_of_its_voxel_and_the_budget_holds():
    points, colours = wavy_panel(20_000, seed=2)
    thinned = thin_points(points, colours, max_points=2_000)
    assert thinned.voxel_m is not None and thinned.voxel_m > 0
    expected = voxel_means(points, colours, thinned.voxel_m)
    assert len(thinned.points) == len(expected) <= 2_000
    # Not thinned further than the budget needs: a surface at the chosen voxel fills most of it.
    assert len(thinned.points) > 2_000 / 4
    got = sorted(zip(map(tuple, thinned.points.astype(np.float64)), map(tuple, thinned.colours), strict=True))
    want = sorted((tuple(p), tuple(c)) for p, c in expected.values())
    np.testing.assert_allclose([p for p, _ in got], [p for p, _ in want], atol=1e-6)
    np.testing.assert_array_equal([c for _, c in got], [c for _, c in want])


def test_a_budget_of_one_point_is_the_cloud_mean():
    points, colours = wavy_panel(500, seed=3)
    thinned = thin_points(points, colours, max_points=1)
    assert thinned.points.shape == (1, 3)
    np.testing.assert_allclose(thinned.points[0], points.astype(np.float64).mean(axis=0), atol=1e-6)
    np.testing.assert_array_equal(thinned.colours[0], np.rint(colours.astype(np.float64).mean(axis=0)))


def test_points_in_one_place_thin_to_one():
    points = np.tile(np.array([[0.5, -1.0, 2.0]], np.float32), (10, 1))
    colours = np.full((10, 3), 7, np.uint8)
    thinned = thin_points(points, colours, max_points=3)
    np.testing.assert_array_equal(thinned.points, points[:1])
    np.testing.assert_array_equal(thinned.colours, colours[:1])


def test_a_budget_below_one_is_refused():
    points, colours = wavy_panel(10, seed=4)
    with pytest.raises(ValueError, match="at least 1"):
        thin_points(points, colours, max_points=0)
