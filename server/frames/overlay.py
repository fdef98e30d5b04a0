"""Drawing detections onto a frame for the inspector: tinted mask, box and a label."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MASK_OPACITY = 0.55
FUSED_COLOUR = (255, 72, 40)  # RGB: part of a finding
UNFUSED_COLOUR = (255, 200, 0)  # RGB: a detection no finding took (no depth, or gated out)


@dataclass(frozen=True)
class OverlayMark:
    """One detection to draw. bbox: (x0, y0, x1, y1) pixels, x1/y1 exclusive; mask: (y1-y0, x1-x0) bool;
    label: text beside the box, or None for none."""

    bbox: tuple[int, int, int, int]
    mask: np.ndarray
    label: str | None
    fused: bool


def draw_marks(rgb: np.ndarray, *, marks: list[OverlayMark]) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> a new (H, W, 3) uint8 RGB with every mark's mask tinted, box and label drawn.

    Labels are drawn after every box and mask, so none is hidden by a neighbouring detection.
    """
    out = rgb.copy()
    height, width = out.shape[:2]
    font_scale = max(0.38, width / 2200)
    thickness = max(1, round(width / 1000))
    labels = []
    for mark in marks:
        box_colour = FUSED_COLOUR if mark.fused else UNFUSED_COLOUR
        colour = np.array(box_colour, dtype=np.float32)
        x0, y0, x1, y1 = (int(v) for v in mark.bbox)
        x0, y0, x1, y1 = max(0, x0), max(0, y0), min(width, x1), min(height, y1)
        if x1 <= x0 or y1 <= y0:
            continue
        mask = mark.mask[: y1 - y0, : x1 - x0]
        region = out[y0:y1, x0:x1].astype(np.float32)
        region[mask] = (1 - MASK_OPACITY) * region[mask] + MASK_OPACITY * colour
        out[y0:y1, x0:x1] = np.round(region).astype(np.uint8)
        cv2.rectangle(out, (x0, y0), (x1 - 1, y1 - 1), box_colour, thickness, cv2.LINE_AA)
        if mark.label:
            labels.append((mark.label, (x0, y0, y1), box_colour))
    for text, anchor, label_colour in labels:
        _draw_label(out, text, anchor=anchor, colour=label_colour, font_scale=font_scale, thickness=thickness)
    return out


def _draw_label(
    out: np.ndarray,
    text: str,
    *,
    anchor: tuple[int, int, int],
    colour: tuple[int, int, int],
    font_scale: float,
    thickness: int,
) -> None:
    # Above the box when there is room, else just inside its bottom edge, so the label never hides the defect.
    x0, y0, y1 = anchor
    (text_w, text_h), baseline = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, font_scale, thickness)
    pad = 3
    box_h = text_h + baseline + 2 * pad
    top = y0 - box_h if y0 - box_h >= 0 else min(y1, out.shape[0] - box_h)
    left = min(x0, max(0, out.shape[1] - text_w - 2 * pad))
    cv2.rectangle(out, (left, top), (left + text_w + 2 * pad, top + box_h), colour, cv2.FILLED)
    cv2.putText(
        out,
        text,
        (left + pad, top + pad + text_h),
        cv2.FONT_HERSHEY_SIMPLEX,
        font_scale,
        (15, 15, 15),
        thickness,
        cv2.LINE_AA,
    )
