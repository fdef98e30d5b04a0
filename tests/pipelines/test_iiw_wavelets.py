"""The Mallat-Zhong filter bank of the IIW detector: coefficients, a trous dilation, the transform itself and the
propagation depth of step, ramp and thin-line edges."""

from __future__ import annotations

import numpy as np
import pytest

from iiw.pipelines.detect.iiw.propagation import propagation_depth
from iiw.pipelines.detect.iiw.wavelets import (
    G0,
    H0,
    a_trous,
    angle_difference,
    link_edges,
    modulus_maxima,
    scale_edges,
    wavelet_transform,
)


def test_the_filter_bank_is_the_papers():
    assert H0.tolist() == [0.125, 0.375, 0.375, 0.125]
    assert G0.tolist() == [-2.0, 2.0]
    assert H0.sum() == 1.0 and G0.sum() == 0.0


@pytest.mark.parametrize(
    "level, h, g",
    [
        (0, [0.125, 0.375, 0.375, 0.125], [-2, 2]),
        (1, [0.125, 0, 0.375, 0, 0.375, 0, 0.125], [-2, 0, 2]),
        (2, [0.125, 0, 0, 0, 0.375, 0, 0, 0, 0.375, 0, 0, 0, 0.125], [-2, 0, 0, 0, 2]),
    ],
)
def test_a_trous_inserts_two_to_the_n_minus_one_zeros(level, h, g):
    assert a_trous(H0, level).tolist() == h
    assert a_trous(G0, level).tolist() == g


def _correlate(image: np.ndarray, kernel: np.ndarray, axis: int) -> np.ndarray:
    """Reference correlation along one axis with the kernel's anchor at len // 2 (zero outside; the test
    impulse sits far from the border)."""
    anchor = len(kernel) // 2
    out = np.zeros_like(image)
    for k, weight in enumerate(kernel):
        out += weight * np.roll(image, anchor - k, axis=axis)
    return out


def test_the_transform_of_an_impulse_is_the_filter_bank_applied_by_rows_and_columns():
    image = np.zeros((64, 64), dtype=np.float32)
    image[30, 33] = 1.0
    scales = wavelet_transform(image)
    assert [s.scale for s in scales] == [1, 2, 4]
    smoothed = image.astype(np.float64)
    for level, scale in enumerate(scales):
        g, h = a_trous(G0, level), a_trous(H0, level)
        np.testing.assert_allclose(scale.wx, _correlate(smoothed, g, axis=1), atol=1e-6)
        np.testing.assert_allclose(scale.wy, _correlate(smoothed, g, axis=0), atol=1e-6)
        np.testing.assert_allclose(scale.magnitude, np.hypot(scale.wx, scale.wy), atol=1e-6)
        smoothed = _correlate(_correlate(smoothed, h, axis=1), h, axis=0)
    # Scale 1 along x is 2 * (f[x] - f[x - 1]): +2 on the impulse, -2 just right of it.
    assert scales[0].wx[30, 33] == 2.0 and scales[0].wx[30, 34] == -2.0


def test_a_vertical_step_gives_twice_its_height_pointing_dark_to_bright():
    image = np.full((20, 40), 50.0, dtype=np.float32)
    image[:, 20:] = 90.0
    one = wavelet_transform(image)[0]
    assert np.allclose(one.wx[:, 20], 80.0) and np.allclose(one.wy[:, 20], 0.0)
    assert np.allclose(one.angle[:, 20], 0.0)
    maxima = modulus_maxima(one)
    assert maxima[:, 20].all() and not maxima[:, :19].any() and not maxima[:, 22:].any()


def test_linking_follows_angles_and_splits_where_they_turn_too_far():
    points = np.zeros((5, 12), dtype=bool)
    points[2, :] = True
    angle = np.zeros((5, 12))
    angle[2, 6:] = np.radians(50.0)
    labels, count = link_edges(points, angle, max_angle_deg=30.0)
    assert count == 2 and len(set(labels[2, :6])) == 1 and labels[2, 0] != labels[2, 6]
    labels, count = link_edges(points, angle, max_angle_deg=60.0)
    assert count == 1
    assert angle_difference(np.array([np.pi - 0.1]), np.array([-np.pi + 0.1]))[0] == pytest.approx(0.2)


def _edges_and_depth(image: np.ndarray):
    scales = wavelet_transform(image.astype(np.float32))
    found = [scale_edges(s, percentile=90, max_angle_deg=60, low_fraction=0.5) for s in scales]
    depth = propagation_depth(
        [f[0] for f in found], [f[1] for f in found], [s.angle for s in scales], max_angle_deg=60
    ).depth
    return scales, found[0][0], depth


def _depth_at(labels: np.ndarray, depth: np.ndarray, column: int) -> int:
    values, counts = np.unique(labels[:, column][labels[:, column] > 0], return_counts=True)
    return int(depth[values[counts.argmax()]])


def test_step_edges_of_wide_objects_propagate_through_all_scales_a_thin_lines_fade():
    """Stripes 16 px wide (the step edges of large objects) hold the histogram of every scale; a line 1 px wide
    (the two step edges of a crack) is the strongest thing at scale 1 and, smoothed away, drops below the
    threshold of scale 4: depth 3 for the stripes, 2 for the line."""
    rng = np.random.default_rng(0)
    x = np.arange(256)
    image = np.full((96, 256), 100.0)
    image[:, :128] += 80.0 * ((x[:128] // 16) % 2)[None]
    image[:, 192] -= 100.0
    image += rng.normal(0.0, 2.0, image.shape)
    _, labels, depth = _edges_and_depth(image)
    assert [_depth_at(labels, depth, c) for c in (16, 32, 48, 64, 80, 96, 112)] == [3] * 7
    assert _depth_at(labels, depth, 192) == 2 and _depth_at(labels, depth, 193) == 2


def test_across_scales_a_step_stays_level_a_ramp_grows_and_a_thin_line_falls():
    """Mallat and Zhong's reading of the maxima across scales: the response to a step is about constant, to a
    ramp it grows with the scale and to a thin line it decays."""
    x = np.arange(200)
    step = np.where(x >= 100, 40.0, 0.0)
    ramp = np.clip((x - 92) / 16.0, 0.0, 1.0) * 40.0
    line = np.where(x == 100, 40.0, 0.0)
    peaks = {}
    for name, profile in (("step", step), ("ramp", ramp), ("line", line)):
        scales = wavelet_transform(np.tile(profile, (16, 1)).astype(np.float32))
        peaks[name] = [float(s.magnitude[8].max()) for s in scales]
    step1, step2, step4 = peaks["step"]
    assert step1 == pytest.approx(80.0) and min(step2, step4) > 0.6 * step1
    assert peaks["ramp"][0] < peaks["ramp"][1] < peaks["ramp"][2]
    assert peaks["line"][0] > peaks["line"][1] > peaks["line"][2]
