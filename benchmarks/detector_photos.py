"""Baseline detector on real crack photos: pixel precision and recall (2 px tolerance) against their masks.

    .venv/bin/python benchmarks/detector_photos.py [--shared-data DIR]   (default: IIW_SHARED_DATA_DIR or ../shared/data)

Two settings: the defaults (tuned for riveted aircraft panels, which reject long straight dark lines as seams)
and the photo settings (baseline.PHOTO_PARAMS: the seam limits lifted, since road and concrete cracks often cross
the whole photo).
"""

from __future__ import annotations

import argparse
import json
from datetime import date
from pathlib import Path

import cv2
import numpy as np
from machine import machine_description

from iiw.pipelines import registry
from iiw.pipelines.detect.baseline import PHOTO_PARAMS
from iiw.pipelines.detect.evaluation import PixelScore
from iiw.pipelines.recordings.images import load_still
from iiw.server.config import Settings

SETS = {"cfd_crackforest": "*.jpg", "deepcrack_samples": "*.png", "uav75": "*.jpg"}


def score_set(folder: Path, pattern: str, params: dict) -> PixelScore:
    detector = registry.get("detector", "baseline")
    score = PixelScore()
    for path in sorted((folder / "images").glob(pattern)):
        image = load_still(path)
        expected = cv2.imread(str(folder / "masks" / f"{path.stem}.png"), cv2.IMREAD_GRAYSCALE) > 127
        predicted = np.zeros(expected.shape, dtype=bool)
        for detection in detector.run(image, params).detections:
            predicted |= detection.full_mask(*expected.shape)
        score.add(predicted, expected, tolerance_px=2)
    return score


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--shared-data", type=Path, default=Settings().shared_data_dir)
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("results") / "detector_photos.json")
    args = parser.parse_args()
    rows = []
    for name, pattern in SETS.items():
        folder = args.shared_data / name
        if not folder.is_dir():
            print(f"{name}: absent, skipped")
            continue
        images = len(list((folder / "images").glob(pattern)))
        for setting, params in (("defaults", {}), ("seam limits lifted", PHOTO_PARAMS)):
            score = score_set(folder, pattern, params)
            rows.append(
                {
                    "set": name,
                    "images": images,
                    "setting": setting,
                    "precision": score.precision,
                    "recall": score.recall,
                }
            )
            print(
                f"{name:18} {images:3} images, {setting:18}: precision {score.precision:.2f}, recall {score.recall:.2f}"
            )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps({"date": date.today().isoformat(), "machine": machine_description(), "rows": rows}, indent=2) + "\n"
    )


if __name__ == "__main__":
    main()
