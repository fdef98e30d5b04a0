"""Image decoding for recordings and stills: every supported kind becomes (H, W, 3) uint8 RGB."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from iiw.pipelines.errors import RecordingError
from iiw.pipelines.recordings.images import load_colour, load_still


def test_colour_png_is_returned_as_rgb(tmp_path):
    bgr = np.zeros((4, 6, 3), np.uint8)
    bgr[..., 0] = 200  # blue in OpenCV's order
    cv2.imwrite(str(tmp_path / "c.png"), bgr)
    rgb = load_colour(tmp_path / "c.png", width=6, height=4)
    assert rgb.shape == (4, 6, 3) and rgb[0, 0].tolist() == [0, 0, 200]


def test_grey_and_sixteen_bit_frames_become_grey_rgb(tmp_path):
    grey = np.arange(24, dtype=np.uint8).reshape(4, 6) * 10
    cv2.imwrite(str(tmp_path / "g.png"), grey)
    rgb = load_colour(tmp_path / "g.png", width=6, height=4)
    assert np.array_equal(rgb[..., 0], grey) and np.array_equal(rgb[..., 2], grey)
    twelve_bit = np.arange(24, dtype=np.uint16).reshape(4, 6) * 178  # max 4094
    cv2.imwrite(str(tmp_path / "w.png"), twelve_bit)
    scaled = load_still(tmp_path / "w.png")
    assert scaled[..., 1].max() == 255 and scaled[0, 1, 0] == round(178 * 255 / 4094)


def test_wrong_size_and_corrupt_files_are_named(tmp_path):
    cv2.imwrite(str(tmp_path / "small.png"), np.zeros((4, 6, 3), np.uint8))
    with pytest.raises(RecordingError, match=r"small\.png: is 6x4 pixels, but the camera is 8x4"):
        load_colour(tmp_path / "small.png", width=8, height=4)
    (tmp_path / "bad.jpg").write_bytes(b"\xff\xd8\xff garbage")
    with pytest.raises(RecordingError, match=r"bad\.jpg: is not a decodable PNG or JPEG"):
        load_still(tmp_path / "bad.jpg")
