"""Crack masks from IIW's shipped crack-segmentation network (a U-Net, training/train_crackseg.py; model card
pipelines/models/crackseg.md), run through onnxruntime in overlapping tiles so that an image of any size is seen
at its own resolution.

Each connected group of crack pixels is one detection whose mask is the crack's own pixels, so localization
(pipelines/geometry/sizing.py) measures its length along the skeleton and its widths in millimetres from them,
rather than guessing them from a box.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from iiw.pipelines.detect.onnx_model import (
    LoadedModel,
    ModelError,
    ModelName,
    load_model,
    resolve_model_path,
    rgb_uint8,
)
from iiw.pipelines.detect.types import Detection, DetectorOutput
from iiw.pipelines.params import slider
from iiw.pipelines.registry import register

SHIPPED_MODEL = "crackseg.onnx"
# Tile sides are multiples of the network's total down-sampling, its metadata `stride` (8 where it names none).
_DEFAULT_STRIDE = 8
# Tiles overlap by this much, and each pixel takes the mean of the tiles that see it, so that a crack crossing
# a tile's edge is seen with context on both sides.
_OVERLAP_PX = 32


class CrackSegParams(BaseModel):
    """Parameters of the crack-mask network."""

    model_config = ConfigDict(extra="forbid")

    model: ModelName = Field(
        "",
        description="Name of a crack-mask ONNX model in the models folder or IIW_MODELS_DIR; empty for IIW's shipped one",
    )
    threshold: float = slider(
        0.5, ge=0.05, le=0.95, step=0.05, help="Pixels whose crack probability reaches this are crack pixels"
    )
    min_area_px: int = slider(20, ge=1, le=5000, step=1, unit="px", help="Smaller groups of crack pixels are dropped")
    tile_px: int = slider(
        512, ge=64, le=2048, step=32, unit="px", help="Side of the tiles the image is run in (memory vs. speed)"
    )
    threads: int = slider(2, ge=1, le=16, step=1, help="CPU threads onnxruntime may use")


@register("detector", "crackseg", CrackSegParams)
def detect_crackseg(image: np.ndarray, *, params: CrackSegParams) -> DetectorOutput:
    """Crack pixels by a small segmentation network, grouped into one detection per connected crack.

    image: (H, W, 3) uint8/uint16 RGB or (H, W) grey; not modified.
    Returns kind 'crack' detections: bbox (x0, y0, x1, y1) pixels, x1 and y1 exclusive; mask the crack's pixels
    in the box; confidence the mean crack probability over them. Sorted by confidence, highest first. No rivets.
    """
    rgb = rgb_uint8(image, "crackseg")
    if rgb.shape[0] == 0 or rgb.shape[1] == 0:
        return DetectorOutput(())
    loaded = load_model(resolve_model_path(params.model, SHIPPED_MODEL), threads=params.threads)
    probability = crack_probability(loaded, rgb, tile_px=params.tile_px)
    crack = (probability >= params.threshold).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(crack, connectivity=8)
    detections = []
    for group in range(1, count):
        x, y, w, h, area = stats[group]
        if area < params.min_area_px:
            continue
        mask = labels[y : y + h, x : x + w] == group
        confidence = float(probability[y : y + h, x : x + w][mask].mean())
        detections.append(
            Detection(kind="crack", confidence=confidence, bbox=(int(x), int(y), int(x + w), int(y + h)), mask=mask)
        )
    return DetectorOutput(tuple(sorted(detections, key=lambda d: d.confidence, reverse=True)))


def crack_probability(loaded: LoadedModel, rgb: np.ndarray, *, tile_px: int) -> np.ndarray:
    """(H, W) float32 crack probability of an (H, W, 3) uint8 RGB image, run in overlapping tiles."""
    height, width = rgb.shape[:2]
    if loaded.input_hw is not None:
        raise ModelError(
            loaded.path,
            f"takes a fixed {loaded.input_hw[1]}x{loaded.input_hw[0]} input; a crack-mask "
            "model must take any size (a multiple of its stride)",
        )
    multiple = loaded.metadata.get("stride", _DEFAULT_STRIDE)
    if not isinstance(multiple, int) or not 1 <= multiple <= 256:
        raise ModelError(
            loaded.path, f"metadata 'stride' must be a whole number of pixels 1..256, got {multiple!r:.40}"
        )
    tile = max(multiple, tile_px // multiple * multiple)
    # Pad to whole multiples of the stride (reflecting, so the border looks like surface, not a black edge).
    padded_h = math.ceil(height / multiple) * multiple
    padded_w = math.ceil(width / multiple) * multiple
    padded = cv2.copyMakeBorder(rgb, 0, padded_h - height, 0, padded_w - width, cv2.BORDER_REFLECT_101)
    total = np.zeros((padded_h, padded_w), dtype=np.float32)
    seen = np.zeros((padded_h, padded_w), dtype=np.float32)
    for y0 in _starts(padded_h, tile, multiple):
        for x0 in _starts(padded_w, tile, multiple):
            window = padded[y0 : y0 + tile, x0 : x0 + tile]
            batch = window.transpose(2, 0, 1)[None].astype(np.float32) / 255.0
            output = loaded.run(batch)[0]
            if output.shape != (1, 1, *window.shape[:2]):
                raise ModelError(
                    loaded.path,
                    f"output shape {output.shape} for a {batch.shape} input; a crack-mask "
                    "model gives (1, 1, H, W), one probability per pixel",
                )
            total[y0 : y0 + tile, x0 : x0 + tile] += output[0, 0]
            seen[y0 : y0 + tile, x0 : x0 + tile] += 1.0
    return (total / seen)[:height, :width]


def _starts(length: int, tile: int, multiple: int = _DEFAULT_STRIDE) -> list[int]:
    """Tile starts covering 0..length with tiles of `tile` (the last flush with the end), overlapping by at
    least _OVERLAP_PX where there is more than one; multiples of `multiple` except the last."""
    if length <= tile:
        return [0]
    step = max(multiple, (tile - _OVERLAP_PX) // multiple * multiple)
    starts = list(range(0, length - tile, step))
    return starts + [length - tile]
