"""The image contract of the pipelines, checked and converted in one place.

A pipeline image is (H, W) grey or (H, W, 3) RGB, uint8 or uint16; a light sweep stacks N of them. Grey is the
ITU-R BT.601 luma of RGB, on a 0..255 float32 scale whatever the image's dtype.
"""

from __future__ import annotations

import cv2
import numpy as np

from iiw.pipelines.errors import ParameterError

SUPPORTED_DTYPES = (np.uint8, np.uint16)
LUMA_WEIGHTS = (0.299, 0.587, 0.114)  # ITU-R BT.601, OpenCV's RGB2GRAY


def require_image(image: object, *, owner: str, sweep: bool = False) -> None:
    """ParameterError naming `owner` (e.g. "filter 'clahe'") unless `image` is a numpy array, uint8 or uint16,
    of shape (H, W) or (H, W, 3); with sweep, also (N, H, W) or (N, H, W, 3)."""
    if not isinstance(image, np.ndarray):
        raise ParameterError(f"{owner}: image must be a numpy array, not {type(image).__name__}")
    if image.dtype not in SUPPORTED_DTYPES:
        raise ParameterError(f"{owner}: image dtype must be uint8 or uint16, not {image.dtype}")
    single = image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)
    if sweep and not (single or image.ndim == 3 or (image.ndim == 4 and image.shape[3] == 3)):
        raise ParameterError(f"{owner}: image must be (H, W), (H, W, 3) or a sweep (N, H, W[, 3]), not {image.shape}")
    if not sweep and not single:
        raise ParameterError(f"{owner}: image must be (H, W) grey or (H, W, 3) RGB, not {image.shape}")


def full_scale(dtype: np.dtype) -> float:
    """The brightest value of `dtype`: 255 or 65535."""
    return float(np.iinfo(dtype).max)


def to_float(image: np.ndarray) -> np.ndarray:
    """float32 copy of a uint8 or uint16 image on the 0..255 scale (uint16 is scaled by 255 / 65535)."""
    scale = np.float32(1.0 if image.dtype == np.uint8 else 255.0 / 65535.0)
    return image.astype(np.float32) * scale


def to_grey(image: np.ndarray) -> np.ndarray:
    """(H, W) float32 grey in 0..255 from a (H, W) or (H, W, 3) RGB image, uint8 or uint16; a sweep
    (N, H, W) or (N, H, W, 3) gives (N, H, W). A 3-D array whose last axis has 3 entries is one RGB image."""
    grey = to_float(image)
    if grey.ndim == 2 or (grey.ndim == 3 and grey.shape[2] != 3):
        return grey
    if not grey.size:
        return grey[..., 0]
    if grey.ndim == 3:
        return cv2.cvtColor(grey, cv2.COLOR_RGB2GRAY)
    # One product over the whole sweep; it rounds differently from OpenCV's by at most 2e-5 of a grey level, and
    # the iiw detector's boxes were tuned on it.
    return grey @ np.array(LUMA_WEIGHTS, dtype=np.float32)


def to_rgb_uint8(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB from a (H, W) or (H, W, 3) image, uint8 or uint16 (its top 8 bits); grey is repeated
    into the three channels. A uint8 RGB image is returned as it is."""
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    return np.repeat(image[..., None], 3, axis=2) if image.ndim == 2 else image
