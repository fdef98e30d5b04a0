"""Crops of a detection from its stored frame: raw, and enhanced by the filter chain of the run that found it
(or the flight's saved chain), with the detection's mask outlined. Used by the triage panel and the report."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np

from iiw.pipelines.enhance.chain import FilterChain
from iiw.server.frames.storage import decode_mask_png, encode_jpeg, load_colour
from iiw.server.models import Detection

CropView = Literal["raw", "enhanced"]
MARGIN_PX = 32
OUTLINE_RGB = (255, 64, 32)


def enhancement_chain(detection: Detection) -> FilterChain:
    """The chain the detection was found with; failing that (a run without filters) the flight's saved one."""
    run = getattr(detection, "run", None)
    spec: list[dict[str, Any]] = [
        {"name": step["name"], "params": step.get("params", {})}
        for step in ((run.pipeline or {}).get("filters") or [] if run is not None else [])
    ]
    if not spec:
        spec = list(getattr(detection.frame.flight, "default_chain", None) or [])
    return FilterChain.of(spec)


def crop_box(detection: Detection, *, width: int, height: int, margin: int = MARGIN_PX) -> tuple[int, int, int, int]:
    """The detection's box grown by `margin` pixels on each side, clipped to the image: x0, y0, x1, y1."""
    return (
        max(0, detection.x0 - margin),
        max(0, detection.y0 - margin),
        min(width, detection.x1 + margin),
        min(height, detection.y1 + margin),
    )


def detection_crop(
    data_dir: Path, detection: Detection, *, view: CropView = "raw", margin: int = MARGIN_PX, outline: bool = True
) -> np.ndarray:
    """(h, w, 3) uint8 RGB crop around the detection (its box grown by `margin` pixels), with its mask outlined
    unless not `outline` (the report's clean crops)."""
    image = load_colour(data_dir, detection.frame.colour_path)
    if view == "enhanced":
        image = _as_rgb(enhancement_chain(detection).apply(image)[0])
    height, width = image.shape[:2]
    x0, y0, x1, y1 = crop_box(detection, width=width, height=height, margin=margin)
    crop = np.ascontiguousarray(image[y0:y1, x0:x1])
    if not outline:
        return crop
    mask = np.zeros(crop.shape[:2], np.uint8)
    box_mask = decode_mask_png(detection.mask_png).astype(np.uint8)
    oy, ox = detection.y0 - y0, detection.x0 - x0
    mask[oy : oy + box_mask.shape[0], ox : ox + box_mask.shape[1]] = box_mask
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(crop, contours, -1, OUTLINE_RGB, 1)
    return crop


def detection_crop_jpeg(data_dir: Path, detection: Detection, *, view: CropView = "raw") -> bytes:
    return encode_jpeg(detection_crop(data_dir, detection, view=view))


def _as_rgb(image: np.ndarray) -> np.ndarray:
    """A filter's output (grey or colour, any numeric type) as displayable uint8 RGB."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        finite = np.nan_to_num(image.astype(np.float64))
        low, high = float(finite.min()), float(finite.max())
        image = (
            np.zeros(finite.shape, np.uint8) if high <= low else ((finite - low) / (high - low) * 255).astype(np.uint8)
        )
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    return image
