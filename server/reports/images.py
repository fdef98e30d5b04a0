"""The report's pictures of a finding: clean crops (nothing drawn on the photo) with a scale bar beneath, and the
whole frame with the finding boxed, so a reader sees both the crack and where on the frame it is."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from iiw.server.frames.storage import load_colour
from iiw.server.models import Detection
from iiw.server.reports.diagram import nice_step
from iiw.server.reviews.crops import CropView, detection_crop

MIN_MARGIN_PX = 48
PRINT_WIDTH_PX = 320  # a crop narrower than this is enlarged (up to 3x) so it prints at a readable size
MAX_ENLARGE = 3
CONTEXT_WIDTH_PX = 640
STRIP_PX = 26
BOX_RGB = (255, 40, 40)
CLOUD_BGRA = (197, 190, 176, 255)  # #b0bec5
CLOUD_SCALE = 2  # raster pixels per diagram unit: about 180 dpi at the 182 mm the diagram prints


def crop_margin(detection: Detection) -> int:
    """Pixels around the box a report crop shows: half the box's longer side, at least MIN_MARGIN_PX."""
    return max(MIN_MARGIN_PX, max(detection.x1 - detection.x0, detection.y1 - detection.y0) // 2)


def millimetres_per_pixel(detection: Detection, *, fx: float) -> float | None:
    """The size of one pixel on the surface at the detection's depth (metres) for a camera of focal length `fx`
    (pixels); None without depth."""
    if detection.depth_m is None or not math.isfinite(detection.depth_m) or detection.depth_m <= 0 or fx <= 0:
        return None
    return detection.depth_m * 1000.0 / fx


def report_crop(data_dir: Path, detection: Detection, *, view: CropView, fx: float) -> np.ndarray:
    """(h, w, 3) uint8 RGB: the clean crop around the detection, enlarged for print, over a strip with its scale
    bar (or "no depth: no scale")."""
    crop = detection_crop(data_dir, detection, view=view, margin=crop_margin(detection), outline=False)
    enlarge = min(MAX_ENLARGE, max(1, math.ceil(PRINT_WIDTH_PX / max(crop.shape[1], 1))))
    if enlarge > 1:
        crop = cv2.resize(crop, None, fx=enlarge, fy=enlarge, interpolation=cv2.INTER_CUBIC)
    mm_per_px = millimetres_per_pixel(detection, fx=fx)
    return with_scale_bar(crop, None if mm_per_px is None else mm_per_px / enlarge)


def with_scale_bar(image: np.ndarray, mm_per_px: float | None) -> np.ndarray:
    """The image over a white strip holding a black bar of a round length (about a third of the width) and its
    length in mm; the photo's own pixels are left as they are."""
    width = image.shape[1]
    strip = np.full((STRIP_PX, width, 3), 255, np.uint8)
    font, size = cv2.FONT_HERSHEY_SIMPLEX, 0.5 * max(1.0, width / 320)  # the label prints as large as the photo
    if mm_per_px is None:
        cv2.putText(strip, "no depth: no scale", (4, 19), font, size, (0, 0, 0), 1, cv2.LINE_AA)
    else:
        millimetres = nice_step(width * mm_per_px, ticks=3)
        length = max(1, round(millimetres / mm_per_px))
        cv2.rectangle(strip, (6, 8), (6 + length, 14), (0, 0, 0), thickness=-1)
        cv2.putText(strip, f"{millimetres:g} mm", (14 + length, 20), font, size, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([image, strip], axis=0)


def context_view(data_dir: Path, detection: Detection) -> np.ndarray:
    """(h, w, 3) uint8 RGB: the detection's whole frame, at most CONTEXT_WIDTH_PX wide, with its box drawn."""
    image = load_colour(data_dir, detection.frame.colour_path)
    factor = min(1.0, CONTEXT_WIDTH_PX / image.shape[1])
    if factor < 1.0:
        image = cv2.resize(image, None, fx=factor, fy=factor, interpolation=cv2.INTER_AREA)
    else:
        image = image.copy()
    corners = [round(v * factor) for v in (detection.x0, detection.y0, detection.x1 - 1, detection.y1 - 1)]
    pad = 3
    cv2.rectangle(
        image, (corners[0] - pad, corners[1] - pad), (corners[2] + pad, corners[3] + pad), BOX_RGB, thickness=2
    )
    return image


def points_png(points: np.ndarray, *, width: float, height: float) -> bytes:
    """(N, 2) points in diagram units (x right, y down) -> a transparent PNG of the diagram's size with a small dot
    at each: the structure's cloud drawn once as a picture, where thousands of vector dots would take the PDF
    renderer many seconds."""
    rows, columns = round(height * CLOUD_SCALE), round(width * CLOUD_SCALE)
    dots = np.zeros((rows, columns), bool)
    pixels = np.round(np.asarray(points, float).reshape(-1, 2) * CLOUD_SCALE).astype(int)
    for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1)):
        x, y = pixels[:, 0] + dx, pixels[:, 1] + dy
        inside = (x >= 0) & (x < columns) & (y >= 0) & (y < rows)
        dots[y[inside], x[inside]] = True
    image = np.zeros((rows, columns, 4), np.uint8)
    image[dots] = CLOUD_BGRA
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise RuntimeError("OpenCV could not encode a PNG")
    return data.tobytes()
