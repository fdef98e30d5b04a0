"""`iiw detect`: a registered detector on still images, with optional binary mask PNGs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from iiw.pipelines import registry
from iiw.pipelines.recordings.images import load_still
from iiw.server.errors import BadInput


def detect_stills(
    images: list[Path], *, detector: str, params: dict[str, Any], masks_dir: Path | None, sweep: bool = False
) -> list[dict[str, Any]]:
    """Detections per image (pixels); with `masks_dir`, writes <image stem>.png there (255 = defect).

    sweep: the images are one light sweep of one spot (same size, the light turned between them): the detector
    gets them as one (N, H, W, 3) stack, and every image reports the sweep's detections.

    Every image is read before any mask is written, so a bad file leaves no partial output.
    """
    entry = registry.get("detector", detector)
    validated = entry.validate(params)
    stems = [path.stem for path in images]
    if masks_dir is not None and len(set(stems)) != len(stems):
        raise BadInput("two images share a file name stem, so their masks would overwrite each other")
    loaded = [(path, load_still(path)) for path in images]
    swept = None
    if sweep:
        shapes = {image.shape for _, image in loaded}
        if len(shapes) != 1:
            raise BadInput(f"the images of a light sweep must all have one size, not {sorted(shapes)}")
        swept = entry.run(np.stack([image for _, image in loaded]), validated).detections
    results, masks = [], []
    for path, image in loaded:
        detections = swept if swept is not None else entry.run(image, validated).detections
        height, width = image.shape[:2]
        mask = np.zeros((height, width), dtype=bool)
        for detection in detections:
            mask |= detection.full_mask(height, width)
        masks.append((path.stem, mask))
        results.append(
            {
                "image": str(path),
                "width": width,
                "height": height,
                "detections": [
                    {"kind": d.kind, "confidence": round(float(d.confidence), 4), "bbox": [int(v) for v in d.bbox]}
                    for d in detections
                ],
            }
        )
    if masks_dir is not None:
        masks_dir.mkdir(parents=True, exist_ok=True)
        for stem, mask in masks:
            cv2.imwrite(str(masks_dir / f"{stem}.png"), mask.astype(np.uint8) * 255)
    return results
