"""The enhancement filters against values worked out by hand on small arrays, and their properties."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from iiw.pipelines import registry
from iiw.pipelines.detect.types import DetectorOutput
from iiw.pipelines.enhance.chain import FilterChain, StereoPair
from iiw.pipelines.enhance.monoscopic import (
    ClaheParams,
    HighFrequencyEmphasisParams,
    UnsharpMaskParams,
    clahe,
    high_frequency_emphasis,
    unsharp_mask,
)
from iiw.pipelines.enhance.stereoscopic import (
    AugmentedStereoParams,
    DisparityAdjustParams,
    StereoViewParams,
    augmented_stereo_emphasis,
    disparity_adjust,
    stereo_emphasis,
    stereo_view,
)
from iiw.pipelines.errors import ParameterError
from tests.conftest import shared_data


def gaussian_weights(sigma: float) -> dict[int, float]:
    """The normalised sampled Gaussian over offsets -r..r, r = ceil(3 sigma), written out from its formula."""
    radius = math.ceil(3 * sigma)
    raw = {k: math.exp(-k * k / (2 * sigma * sigma)) for k in range(-radius, radius + 1)}
    total = sum(raw.values())
    return {k: v / total for k, v in raw.items()}


def emphasised(value: float, low: float, *, gain: float, fraction: float) -> float:
    return gain * (value - low) + fraction * low


# ---- high-frequency emphasis ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "dtype, level, fraction, expected", [(np.uint8, 100, 0.5, 50), (np.uint16, 40000, 0.25, 10000)]
)
def test_emphasis_of_a_flat_image_is_the_low_pass_fraction(dtype, level, fraction, expected):
    flat = np.full((9, 11), level, dtype)
    out = high_frequency_emphasis(
        flat, params=HighFrequencyEmphasisParams(high_pass_gain=3.0, low_pass_fraction=fraction, kernel_sigma_px=2.0)
    )
    assert out.dtype == dtype and out.shape == flat.shape
    assert np.all(out == expected)


def test_emphasis_of_an_impulse():
    """100 everywhere, 200 at the centre; sigma 1: the low-pass at offset (dy, dx) is 100 + 100 w(dy) w(dx)."""
    image = np.full((15, 15), 100, np.uint8)
    image[7, 7] = 200
    out = high_frequency_emphasis(
        image, params=HighFrequencyEmphasisParams(high_pass_gain=2.0, low_pass_fraction=0.5, kernel_sigma_px=1.0)
    )
    w = gaussian_weights(1.0)
    for dy, dx in [(0, 0), (0, 1), (1, 1), (0, 3), (2, 3)]:
        low = 100 + 100 * w[dy] * w[dx]
        value = 200 if (dy, dx) == (0, 0) else 100
        expected = emphasised(value, low, gain=2.0, fraction=0.5)
        assert abs(int(out[7 + dy, 7 + dx]) - expected) <= 0.5 + 1e-3, (dy, dx)
    assert out[7, 7] == round(emphasised(200, 100 + 100 * w[0] ** 2, gain=2.0, fraction=0.5))  # 233
    assert np.all(out[:, :3] == 50) and np.all(out[:3, :] == 50)  # beyond the kernel: half of 100


def test_emphasis_of_a_step_edge():
    """50 left of column 10, 150 from it; sigma 1, gain 3, fraction 0.6, worked out column by column."""
    image = np.full((9, 20), 50, np.uint8)
    image[:, 10:] = 150
    out = high_frequency_emphasis(
        image, params=HighFrequencyEmphasisParams(high_pass_gain=3.0, low_pass_fraction=0.6, kernel_sigma_px=1.0)
    )
    w = gaussian_weights(1.0)
    for column in range(4, 16):
        low = 50 + 100 * sum(weight for k, weight in w.items() if column + k >= 10)
        value = 150 if column >= 10 else 50
        expected = min(255.0, max(0.0, emphasised(value, low, gain=3.0, fraction=0.6)))
        assert np.all(np.abs(out[:, column].astype(float) - expected) <= 0.5 + 1e-3), column
    # The dark side undershoots to black just before the edge, the bright side overshoots: the edge stands out.
    assert out[0, 9] < out[0, 5] and out[0, 10] > out[0, 14]


def _high_frequency_share(image: np.ndarray, cutoff: float = 0.15) -> float:
    """Fraction of the image's energy (DC excluded) at spatial frequencies above `cutoff` cycles per pixel."""
    spectrum = np.abs(np.fft.fft2(image.astype(np.float64))) ** 2
    fy, fx = np.meshgrid(np.fft.fftfreq(image.shape[0]), np.fft.fftfreq(image.shape[1]), indexing="ij")
    radius = np.hypot(fx, fy)
    spectrum[0, 0] = 0.0
    return float(spectrum[radius > cutoff].sum() / spectrum.sum())


def test_emphasis_raises_the_high_frequency_share_monotonically_with_the_gain():
    rng = np.random.default_rng(1)
    rows, columns = np.mgrid[0:128, 0:128]
    shading = 30000 + 8000 * np.sin(rows / 40.0) * np.cos(columns / 55.0)
    texture = cv2.GaussianBlur(rng.normal(0, 600, (128, 128)), (0, 0), 0.7)
    image = np.clip(shading + texture, 0, 65535).astype(np.uint16)  # 16-bit: nothing saturates
    shares = [
        _high_frequency_share(
            high_frequency_emphasis(
                image,
                params=HighFrequencyEmphasisParams(high_pass_gain=gain, low_pass_fraction=0.8, kernel_sigma_px=3.0),
            )
        )
        for gain in (0.5, 1.0, 2.0, 4.0, 8.0)
    ]
    assert all(later > earlier for earlier, later in zip(shares, shares[1:], strict=False)), shares
    assert shares[0] < _high_frequency_share(image) < shares[-1]


def test_colour_is_emphasised_on_luminance_and_keeps_a_grey_image_grey():
    rng = np.random.default_rng(2)
    grey = cv2.GaussianBlur(rng.integers(40, 200, (32, 32)).astype(np.uint8), (3, 3), 0)
    colour = np.repeat(grey[..., None], 3, axis=2)
    settings = HighFrequencyEmphasisParams(high_pass_gain=2.5, low_pass_fraction=0.7, kernel_sigma_px=1.5)
    from_grey = high_frequency_emphasis(grey, params=settings)
    from_colour = high_frequency_emphasis(colour, params=settings)
    # BT.601 Y of a grey pixel is the grey value; the YCrCb round trip may move a channel by one level.
    assert np.abs(from_colour.astype(int) - from_grey[..., None].astype(int)).max() <= 1


# ---- unsharp mask, CLAHE --------------------------------------------------------------------------


def test_unsharp_mask_of_an_impulse_and_a_flat_image():
    image = np.full((15, 15), 100, np.uint8)
    image[7, 7] = 140
    out = unsharp_mask(image, params=UnsharpMaskParams(amount=1.5, radius_px=1.0, threshold=0.0))
    w = gaussian_weights(1.0)
    for dy, dx in [(0, 0), (0, 1), (1, 2)]:
        value = 140 if (dy, dx) == (0, 0) else 100
        low = 100 + 40 * w[dy] * w[dx]
        assert abs(int(out[7 + dy, 7 + dx]) - (value + 1.5 * (value - low))) <= 0.5 + 1e-3
    flat = np.full((8, 8), 77, np.uint8)
    assert np.array_equal(unsharp_mask(flat, params=UnsharpMaskParams(amount=3.0, radius_px=2.0, threshold=0.0)), flat)


def test_unsharp_mask_leaves_detail_below_the_threshold_alone():
    image = np.full((15, 15), 100, np.uint8)
    image[7, 7] = 110  # its detail is at most 10 (1 - w0^2) < 10 levels
    assert np.array_equal(
        unsharp_mask(image, params=UnsharpMaskParams(amount=2.0, radius_px=1.0, threshold=10.0)), image
    )
    sharpened = unsharp_mask(image, params=UnsharpMaskParams(amount=2.0, radius_px=1.0, threshold=5.0))
    assert sharpened[7, 7] > 110 and sharpened[0, 0] == 100  # the centre's detail passes; the flat rim does not


def test_clahe_with_one_unclipped_tile_is_histogram_equalisation():
    """Eight bands of 512 pixels each; the clip (40 x 4096 / 256 = 640 per bin) does not bite, so each band maps
    to 255 x (its cumulative count) / 4096."""
    image = np.repeat(np.arange(10, 90, 10, dtype=np.uint8), 8)[None, :].repeat(64, axis=0)
    out = clahe(image, params=ClaheParams(clip_limit=40.0, tile_grid=1))
    expected = [round(255 * (k + 1) / 8) for k in range(8)]  # 32, 64, 96, 128, 159, 191, 223, 255
    assert [int(out[0, 8 * k]) for k in range(8)] == expected
    assert np.all(out == out[0])


def test_clahe_of_colour_equalises_luminance_only():
    rng = np.random.default_rng(3)
    grey = rng.integers(60, 120, (64, 64)).astype(np.uint8)
    colour = np.repeat(grey[..., None], 3, axis=2)
    expected = clahe(grey, params=ClaheParams(clip_limit=3.0, tile_grid=4))
    assert (
        np.abs(clahe(colour, params=ClaheParams(clip_limit=3.0, tile_grid=4)).astype(int) - expected[..., None]).max()
        <= 1
    )


# ---- stereo ---------------------------------------------------------------------------------------


def _featured_pair() -> StereoPair:
    """Flat 100 left and right images with a few bright thin features (a scratch, dots), the right one 5 px left."""
    left = np.full((40, 60), 100, np.uint8)
    left[10, 20:35] = 190
    left[25, 40] = left[30, 12] = 200
    right = np.zeros_like(left)
    right[:, :-5] = left[:, 5:]
    right[:, -5:] = 100
    return StereoPair(left, right)


def test_stereo_emphasis_is_the_emphasis_of_each_side():
    pair = _featured_pair()
    settings = HighFrequencyEmphasisParams(high_pass_gain=3.0, low_pass_fraction=0.5, kernel_sigma_px=1.5)
    out = stereo_emphasis(pair.left, right=pair.right, params=settings)
    assert np.array_equal(out.left, high_frequency_emphasis(pair.left, params=settings))
    assert np.array_equal(out.right, high_frequency_emphasis(pair.right, params=settings))


@pytest.mark.parametrize("offset", [3, -4, 7])
def test_augmented_stereo_shifts_exactly_the_thresholded_features_by_the_offset(offset):
    pair = _featured_pair()
    settings = dict(high_pass_gain=3.0, low_pass_fraction=0.8, kernel_sigma_px=1.5, threshold_sigmas=2.0)
    unshifted = augmented_stereo_emphasis(
        pair.left, right=pair.right, params=AugmentedStereoParams(depth_offset_px=0, **settings)
    )
    moved = augmented_stereo_emphasis(
        pair.left, right=pair.right, params=AugmentedStereoParams(depth_offset_px=offset, **settings)
    )
    features = unshifted.right != pair.right  # where the features were overlaid, in place
    assert features[10, 15:30].all() and features[25, 35] and not features[35:, :].any()
    # The left image is the same whatever the offset; the right one changes exactly at the features moved by
    # -offset columns, with the values they had in place; every other pixel is the original's.
    assert np.array_equal(moved.left, unshifted.left)
    rows, columns = np.nonzero(features)
    target = columns - offset
    assert np.array_equal(moved.right[rows, target], unshifted.right[rows, columns])
    expected_changed = np.zeros_like(features)
    expected_changed[rows, target] = True
    assert np.array_equal(moved.right != pair.right, expected_changed & (moved.right != pair.right))
    untouched = ~expected_changed
    assert np.array_equal(moved.right[untouched], pair.right[untouched])


def test_disparity_adjustment_moves_the_right_image_only():
    left = np.arange(30, dtype=np.uint8).reshape(5, 6)
    right = left + 100
    out = disparity_adjust(left, right=right, params=DisparityAdjustParams(horizontal_px=2, vertical_px=-1))
    assert np.array_equal(out.left, left)
    expected = np.zeros_like(right)
    expected[0:4, 2:6] = right[1:5, 0:4]  # moved 2 right and 1 up, black where uncovered
    assert np.array_equal(out.right, expected)


def test_stereo_views_compose_the_pair():
    left = np.full((2, 3, 3), (10, 20, 30), np.uint8)
    right = np.full((2, 3, 3), (40, 50, 60), np.uint8)
    side = stereo_view(left, right=right, params=StereoViewParams(mode="side_by_side"))
    assert side.shape == (2, 6, 3) and np.array_equal(side[:, :3], left) and np.array_equal(side[:, 3:], right)
    over = stereo_view(left, right=right, params=StereoViewParams(mode="over_under"))
    assert over.shape == (4, 3, 3) and np.array_equal(over[2:], right)
    anaglyph = stereo_view(left, right=right, params=StereoViewParams(mode="anaglyph"))
    assert anaglyph.shape == (2, 3, 3) and np.all(anaglyph == (10, 50, 60))  # red from left, cyan from right
    grey = stereo_view(
        np.full((2, 2), 7, np.uint8), right=np.full((2, 2), 9, np.uint8), params=StereoViewParams(mode="anaglyph")
    )
    assert np.all(grey == (7, 9, 9))


def test_a_pair_of_different_sizes_is_named():
    with pytest.raises(ParameterError, match="'stereo_view': left and right images differ"):
        stereo_view(
            np.zeros((4, 4), np.uint8), right=np.zeros((4, 5), np.uint8), params=StereoViewParams(mode="anaglyph")
        )


def test_a_stereo_chain_runs_monoscopic_filters_on_both_sides_and_ends_in_a_view():
    pair = _featured_pair()
    chain = FilterChain.of(
        [
            {"name": "clahe"},
            {"name": "disparity_adjust", "params": {"horizontal_px": 1}},
            {"name": "stereo_view", "params": {"mode": "side_by_side"}},
        ]
    )
    assert chain.needs_right
    view, right = chain.apply(pair.left, right=pair.right)
    equalised_left = clahe(pair.left, params=ClaheParams(clip_limit=2.0, tile_grid=8))
    equalised_right = clahe(pair.right, params=ClaheParams(clip_limit=2.0, tile_grid=8))
    assert right is None and view.shape == (40, 120)
    assert np.array_equal(view[:, :60], equalised_left)
    assert np.array_equal(view[:, 61:], equalised_right[:, :-1]) and np.all(view[:, 60] == 0)


@pytest.mark.shared_data
def test_augmented_features_on_middlebury_cones_gain_the_offset_in_disparity():
    """On a real rectified pair with ground-truth disparity d: a left feature at x is found in the augmented
    right image at x - d - offset, no longer at x - d."""
    folder = shared_data("middlebury2003_cones")
    left, right = (cv2.cvtColor(cv2.imread(str(folder / name)), cv2.COLOR_BGR2RGB) for name in ("im2.png", "im6.png"))
    disparity = cv2.imread(str(folder / "disp2.png"), cv2.IMREAD_GRAYSCALE).astype(np.float64) / 4.0
    offset = 6
    settings = dict(high_pass_gain=4.0, low_pass_fraction=0.8, kernel_sigma_px=2.0, threshold_sigmas=2.5)
    augmented = augmented_stereo_emphasis(
        left, right=right, params=AugmentedStereoParams(depth_offset_px=offset, **settings)
    )
    features = np.any(augmented.left != left, axis=2) & (disparity > 0)
    rows, columns = np.nonzero(features)
    known = disparity[rows, columns]
    rows, columns, known = rows[known > 0], columns[known > 0], known[known > 0]

    def mismatch(image: np.ndarray, extra: int) -> float:
        x = np.round(columns - known - extra).astype(int)
        inside = (x >= 0) & (x < image.shape[1])
        left_values = augmented.left[rows[inside], columns[inside]].astype(float)
        return float(np.mean(np.abs(left_values - image[rows[inside], x[inside]].astype(float))))

    assert len(rows) > 2000
    # The emphasised features now match best `offset` px further: they loom above the surface.
    assert mismatch(augmented.right, offset) < 0.8 * mismatch(augmented.right, 0)
    assert min(range(-2, offset + 3), key=lambda extra: mismatch(augmented.right, extra)) == offset


# ---- every registry entry -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "entry", registry.entries("filter") + registry.entries("detector"), ids=lambda e: f"{e.kind}-{e.name}"
)
def test_every_registry_entry_runs_with_its_defaults_on_a_64x64_image(entry):
    rng = np.random.default_rng(4)
    image = rng.integers(0, 256, (64, 64, 3)).astype(np.uint8)
    inputs = {"right": np.roll(image, -3, axis=1)} if "right" in entry.inputs else {}
    result = entry.run(image, entry.validate({}), **inputs)
    if entry.kind == "detector":
        assert isinstance(result, DetectorOutput)
        return
    if isinstance(result, StereoPair):
        result = result.left
    assert result.dtype == np.uint8 and result.shape[0] >= 64 and result.shape[1] >= 64
    for variant in (image[..., 0], image.astype(np.uint16) * 257):  # grey and 16-bit too
        extra = {"right": variant.copy()} if inputs else {}
        out = entry.run(variant, entry.validate({}), **extra)
        assert (out.left if isinstance(out, StereoPair) else out).dtype == variant.dtype


def test_the_registry_hands_each_function_its_validated_model_and_refuses_another_models():
    image = np.random.default_rng(5).integers(0, 256, (32, 32)).astype(np.uint8)
    entry = registry.get("filter", "clahe")
    assert np.array_equal(entry.run(image, {"clip_limit": 3.0}), clahe(image, params=ClaheParams(clip_limit=3.0)))
    with pytest.raises(ParameterError, match="'clahe' takes ClaheParams, not UnsharpMaskParams"):
        entry.run(image, UnsharpMaskParams())
    # A subclass carries other fields: it is not the model either.
    with pytest.raises(ParameterError, match="takes HighFrequencyEmphasisParams, not AugmentedStereoParams"):
        registry.get("filter", "stereo_emphasis").run(image, AugmentedStereoParams(), right=image)


def test_a_function_registers_only_when_it_takes_its_model_as_params():
    def unpacked(image, *, clip_limit, tile_grid):
        return image

    def params_and_right(image, *, params, right):
        return image

    with pytest.raises(ValueError, match=r"must take keyword-only params and the inputs \[\], not \['clip_limit'"):
        registry.register("filter", "unpacked_clahe", ClaheParams)(unpacked)
    with pytest.raises(ValueError, match=r"the inputs \[\], not \['params', 'right'\]"):
        registry.register("filter", "clahe_with_right", ClaheParams)(params_and_right)
    assert {e.name for e in registry.entries("filter")}.isdisjoint({"unpacked_clahe", "clahe_with_right"})


def test_every_filter_schema_has_a_range_or_options_and_help_for_each_parameter():
    for entry in registry.entries("filter"):
        for name, field in entry.schema()["properties"].items():
            assert field.get("description"), (entry.name, name)
            assert ("minimum" in field and "maximum" in field and "step" in field) or "enum" in field, (
                entry.name,
                name,
            )


def test_an_out_of_range_parameter_names_the_range():
    with pytest.raises(ParameterError, match=r"high_pass_gain: .*less than or equal to 10 \(range 0\.0 to 10\.0\)"):
        registry.get("filter", "high_frequency_emphasis").validate({"high_pass_gain": 11})
