"""Rendering a stored frame (or stereo pair) through a filter chain, fast enough to follow a slider.

Decoded frames are cached (decoding a 1280x720 JPEG costs more than most filters), the filters run in OpenCV,
and the result is encoded as a JPEG of moderate quality.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
from sqlalchemy.orm import Session

from iiw.pipelines import registry
from iiw.pipelines.enhance.chain import FilterChain
from iiw.pipelines.errors import ParameterError
from iiw.server.frames.overlay import OverlayMark, draw_marks
from iiw.server.frames.storage import load_colour
from iiw.server.models import Flight, Frame

PREVIEW_JPEG_QUALITY = 80
CACHED_FRAMES = 24


class DecodedFrames:
    """A small thread-safe LRU cache of decoded stored images, keyed by path and modification time.

    The arrays handed out are shared and read-only: filters never modify their input.
    """

    def __init__(self, capacity: int):
        self.capacity = capacity
        self._images: OrderedDict[tuple[str, int], np.ndarray] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, data_dir: Path, relative: str) -> np.ndarray:
        path = data_dir / relative
        try:
            key = (str(path), path.stat().st_mtime_ns)
        except OSError:
            key = (str(path), -1)  # load_colour names the missing file
        with self._lock:
            image = self._images.get(key)
            if image is not None:
                self._images.move_to_end(key)
                return image
        image = load_colour(data_dir, relative)
        image.setflags(write=False)
        with self._lock:
            self._images[key] = image
            while len(self._images) > self.capacity:
                self._images.popitem(last=False)
        return image


# One cache per process: every app in it reads the same files.
FRAMES = DecodedFrames(CACHED_FRAMES)


@dataclass(frozen=True)
class Preview:
    """An encoded preview: the bytes, their media type, how many detections were drawn and the stage timings."""

    content: bytes
    media_type: str
    detection_count: int | None
    timings_ms: dict[str, float]


def render_preview(
    *,
    data_dir: Path,
    frame: Frame,
    chain: FilterChain,
    detector: str | None,
    detector_params: dict[str, Any],
    image_format: Literal["jpeg", "png"],
) -> Preview:
    """The frame through `chain`, optionally with `detector` run on the result and its detections drawn.

    Raises ParameterError for a stereo filter on a mono frame, or a detector on a composed stereo view.
    """
    started = time.perf_counter()
    colour = FRAMES.get(data_dir, frame.colour_path)
    right = None if frame.right_path is None else FRAMES.get(data_dir, frame.right_path)
    loaded = time.perf_counter()
    enhanced, _ = chain.apply(colour, right=right)
    filtered = time.perf_counter()
    count = None
    if detector is not None:
        entry = registry.get("detector", detector)
        if enhanced.shape != colour.shape:
            raise ParameterError("detections can only be drawn on an image of the frame's size, not on a stereo view")
        detections = entry.run(enhanced, detector_params).detections
        count = len(detections)
        marks = [OverlayMark(bbox=d.bbox, mask=d.mask, label=f"{d.confidence:.0%}", fused=False) for d in detections]
        enhanced = draw_marks(_rgb(enhanced), marks=marks)
    detected = time.perf_counter()
    content = _encode(enhanced, image_format)
    encoded = time.perf_counter()
    timings = {
        "load": loaded - started,
        "filter": filtered - loaded,
        "detect": detected - filtered,
        "encode": encoded - detected,
    }
    return Preview(
        content=content,
        media_type=f"image/{image_format}",
        detection_count=count,
        timings_ms={k: v * 1000.0 for k, v in timings.items()},
    )


def save_default_chain(session: Session, *, flight: Flight, chain: FilterChain) -> list[dict[str, Any]]:
    """Store `chain` (every parameter explicit) as the flight's default for new runs; returns what was stored."""
    flight.default_chain = chain.spec()
    return flight.default_chain


def _rgb(image: np.ndarray) -> np.ndarray:
    """(H, W[, 3]) uint8/uint16 -> (H, W, 3) uint8 RGB for drawing."""
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    return image if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)


def _encode(image: np.ndarray, image_format: str) -> bytes:
    rgb = _rgb(image) if image_format == "jpeg" else image
    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR) if rgb.ndim == 3 else rgb
    options = (
        [cv2.IMWRITE_JPEG_QUALITY, PREVIEW_JPEG_QUALITY] if image_format == "jpeg" else [cv2.IMWRITE_PNG_COMPRESSION, 1]
    )
    ok, data = cv2.imencode(f".{'jpg' if image_format == 'jpeg' else 'png'}", bgr, options)
    if not ok:
        raise RuntimeError(f"OpenCV could not encode a {image_format} preview")
    return data.tobytes()
