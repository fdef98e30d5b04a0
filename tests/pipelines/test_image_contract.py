"""pipelines.images: the one check of the image contract and the grey, float and RGB conversions."""

from __future__ import annotations

import numpy as np
import pytest

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.images import full_scale, require_image, to_float, to_grey, to_rgb_uint8


def test_grey_is_the_bt601_luma_on_a_0_to_255_scale():
    rgb = np.array([[[100, 50, 200], [255, 255, 255]]], dtype=np.uint8)
    grey = to_grey(rgb)
    assert grey.shape == (1, 2) and grey.dtype == np.float32
    # 0.299 * 100 + 0.587 * 50 + 0.114 * 200, by hand
    assert grey[0, 0] == pytest.approx(82.05, abs=1e-4) and grey[0, 1] == pytest.approx(255.0, abs=1e-4)
    sixteen = rgb.astype(np.uint16) * 257  # 65535 / 255: the same brightness in 16 bits
    assert np.allclose(to_grey(sixteen), grey, atol=1e-3)


def test_grey_images_and_sweeps_keep_their_layout():
    grey = np.array([[0, 51], [102, 255]], dtype=np.uint8)
    assert np.array_equal(to_grey(grey), grey.astype(np.float32))
    stack = np.stack([grey, 255 - grey])  # (2, 2, 2): a grey sweep, its last axis is not RGB
    assert np.array_equal(to_grey(stack), stack.astype(np.float32))
    rgb = np.zeros((2, 3, 4, 3), np.uint8)
    rgb[1, ..., 1] = 100  # second image: pure green, luma 58.7
    swept = to_grey(rgb)
    assert swept.shape == (2, 3, 4) and np.all(swept[0] == 0) and np.allclose(swept[1], 58.7, atol=1e-4)


def test_float_and_full_scale():
    assert full_scale(np.uint8) == 255.0 and full_scale(np.uint16) == 65535.0
    values = to_float(np.array([0, 32768, 65535], dtype=np.uint16))
    assert values.dtype == np.float32 and np.allclose(values, [0.0, 32768 * 255 / 65535, 255.0])


def test_rgb_uint8_keeps_the_top_byte_and_repeats_grey():
    grey16 = np.array([[0x1234, 0xFF00]], dtype=np.uint16)
    rgb = to_rgb_uint8(grey16)
    assert rgb.shape == (1, 2, 3) and rgb.dtype == np.uint8
    assert rgb[0, 0].tolist() == [0x12] * 3 and rgb[0, 1].tolist() == [0xFF] * 3
    colour = np.full((2, 2, 3), 7, np.uint8)
    assert to_rgb_uint8(colour) is colour


@pytest.mark.parametrize(
    ("image", "sweep", "message"),
    [
        ([[1, 2]], False, "filter 'x': image must be a numpy array, not list"),
        (np.zeros((2, 2), np.float32), False, "filter 'x': image dtype must be uint8 or uint16, not float32"),
        (np.zeros((2, 2, 4), np.uint8), False, r"filter 'x': image must be \(H, W\) grey or \(H, W, 3\) RGB"),
        (np.zeros((3, 2, 2), np.uint8), False, r"not \(3, 2, 2\)"),
        (np.zeros((2, 2, 2, 4), np.uint8), True, r"or a sweep \(N, H, W\[, 3\]\), not \(2, 2, 2, 4\)"),
    ],
)
def test_a_bad_image_is_one_message_naming_its_owner(image, sweep, message):
    with pytest.raises(ParameterError, match=message):
        require_image(image, owner="filter 'x'", sweep=sweep)


def test_good_images_pass():
    for shape in [(4, 5), (4, 5, 3)]:
        require_image(np.zeros(shape, np.uint16), owner="detector 'y'")
    for shape in [(2, 4, 5), (2, 4, 5, 3)]:
        require_image(np.zeros(shape, np.uint8), owner="detector 'y'", sweep=True)
