"""Choose the crack-mask model's default threshold on the TRAIN part of the shared crack sets (never the test part).

    nice -n 10 .venv/bin/python -m training.tune_crackseg [--model pipelines/models/crackseg.onnx]

Prints, per threshold, each set's pixel F1 (2 px tolerance) and their mean; the best mean is the default of
pipelines/detect/crackseg.py's `threshold`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from iiw.pipelines.detect.crackseg import crack_probability
from iiw.pipelines.detect.evaluation import PixelScore
from iiw.pipelines.detect.onnx_model import SHIPPED_MODELS, load_model
from iiw.server.config import Settings
from training.crack_sets import crack_sets

THRESHOLDS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=Settings().shared_data_dir)
    parser.add_argument("--model", type=Path, default=SHIPPED_MODELS / "crackseg.onnx")
    args = parser.parse_args()
    model = load_model(args.model, threads=1)
    f1 = {t: [] for t in THRESHOLDS}
    for name, split in crack_sets(args.data).items():
        maps = [
            (crack_probability(model, image, tile_px=512), mask)
            for image, mask in (item.load() for item in split["train"])
        ]
        for t in THRESHOLDS:
            score = PixelScore()
            for probability, mask in maps:
                score.add(probability >= t, mask, tolerance_px=2)
            p, r = score.precision, score.recall
            f1[t].append(2 * p * r / (p + r) if p + r else 0.0)
        print(name, " ".join(f"{t}: {f1[t][-1]:.3f}" for t in THRESHOLDS), flush=True)
    for t in THRESHOLDS:
        print(f"threshold {t}: mean F1 {np.mean(f1[t]):.3f}")


if __name__ == "__main__":
    main()
