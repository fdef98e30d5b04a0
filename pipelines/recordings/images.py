"""Decoding the colour and depth images of a recording, with one clear error per bad file."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from iiw.pipelines.errors import RecordingError


def _read(path: Path) -> np.ndarray:
    """The bytes of the file at `path`; RecordingError if it cannot be read or is empty."""
    try:
        encoded = np.fromfile(path, dtype=np.uint8)
    except OSError as error:
        raise RecordingError(path, f"cannot be read ({error.strerror or error})") from error
    if encoded.size == 0:
        raise RecordingError(path, "is empty")
    return encoded


def _decode(path: Path, encoded: np.ndarray | None = None) -> np.ndarray:
    """The image at `path` (its bytes `encoded`, when already read) as stored (any depth, any channel count);
    RecordingError if it cannot be decoded."""
    image = cv2.imdecode(_read(path) if encoded is None else encoded, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise RecordingError(path, "is not a decodable PNG or JPEG image (corrupt or truncated)")
    return image


def image_size(path: Path) -> tuple[int, int]:
    """(width, height) in pixels of the image at `path`."""
    height, width = _decode(path).shape[:2]
    return width, height


def _check_size(path: Path, image: np.ndarray, *, width: int, height: int) -> None:
    if image.shape[:2] != (height, width):
        raise RecordingError(path, f"is {image.shape[1]}x{image.shape[0]} pixels, but the camera is {width}x{height}")


def load_colour(path: Path, *, width: int, height: int) -> np.ndarray:
    """(height, width, 3) uint8 RGB from a colour or grey, 8- or 16-bit PNG or JPEG (an alpha channel is dropped)."""
    image = load_still(path)
    _check_size(path, image, width=width, height=height)
    return image


def load_depth(path: Path, *, width: int, height: int, depth_scale: float) -> np.ndarray:
    """(height, width) float32 metres from a 16-bit single-channel depth PNG: raw / depth_scale, 0 stays 0."""
    _, raw = read_depth_png(path, width=width, height=height)
    return raw.astype(np.float32) / np.float32(depth_scale)


def read_depth_png(path: Path, *, width: int, height: int) -> tuple[bytes, np.ndarray]:
    """A 16-bit single-channel depth PNG's bytes and its (height, width) uint16 raw values, read once."""
    encoded = _read(path)
    image = _decode(path, encoded)
    if image.ndim != 2:
        raise RecordingError(path, f"has {image.shape[2]} channels; depth frames must be single-channel")
    if image.dtype != np.uint16:
        bits = image.dtype.itemsize * 8
        raise RecordingError(path, f"is a {bits}-bit image; depth frames must be 16-bit")
    _check_size(path, image, width=width, height=height)
    return encoded.tobytes(), image


def load_still(path: Path) -> np.ndarray:
    """(H, W, 3) uint8 RGB from any 8-bit or 16-bit grey or colour image (a grey camera's frames become grey RGB)."""
    image = _decode(Path(path))
    if image.dtype == np.uint16:
        # Scale by the brightest sample: 10- and 12-bit sensors stored in 16 bits would otherwise look black.
        image = np.round(image.astype(np.float32) * (255.0 / max(int(image.max()), 1))).astype(np.uint8)
    elif image.dtype != np.uint8:
        raise RecordingError(path, f"has {image.dtype} samples; expected 8-bit or 16-bit")
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    if image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2RGB)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
