"""Choose the IIW detector's crack decision (classifier threshold, fill width) on the TRAIN half of each real
crack set (training/iiw_sets.py), beside the baseline detector scored on the same images; never the test half.

    nice -n 19 .venv/bin/python -m training.tune_iiw_detector [--sets uav75 cfd_crackforest ...] [--per-set N]

The edges, features and classifier probabilities of each image are computed once (scope 'image', the other
parameters at their defaults); every threshold and width is then scored on them. Prints, per set, the pixel F1
(2 px tolerance) of each setting and of the baseline (defaults and seam limits lifted).
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import numpy as np

from iiw.pipelines import registry
from iiw.pipelines.detect.evaluation import PixelScore
from iiw.pipelines.detect.iiw.detector import IIWParams, analyse, crack_lines
from iiw.pipelines.detect.threshold_sweep import f_measure
from iiw.server.config import Settings
from training.iiw_sets import REAL_SETS, real_examples

THRESHOLDS = (0.4, 0.5, 0.6, 0.7, 0.8)
WIDTHS = (3.0, 5.0, 7.0)
SEAM_LIMITS_LIFTED = {"max_span_fraction": 1.0, "max_length_px": 5000.0, "straight_line_px": 5000.0}


def baseline_mask(image: np.ndarray, params: dict, shape: tuple[int, int]) -> np.ndarray:
    entry = registry.get("detector", "baseline")
    mask = np.zeros(shape, dtype=bool)
    for detection in entry.run(image, entry.validate(params)).detections:
        mask |= detection.full_mask(*shape)
    return mask


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--shared-data", type=Path, default=Settings().shared_data_dir)
    parser.add_argument("--sets", nargs="+", choices=list(REAL_SETS), default=list(REAL_SETS))
    parser.add_argument("--per-set", type=int, default=None, help="at most this many train-half images per set")
    args = parser.parse_args()
    settings = list(itertools.product(THRESHOLDS, WIDTHS))
    for name in args.sets:
        scores = {setting: PixelScore() for setting in settings}
        baselines = {"baseline defaults": PixelScore(), "baseline seam limits lifted": PixelScore()}
        examples = list(real_examples(args.shared_data, name, half="train", limit=args.per_set))
        for example in examples:
            analysis = analyse(example.image, IIWParams(scope="image"))
            for threshold, width in settings:
                params = IIWParams(scope="image", classifier_threshold=threshold, max_crack_width_px=width)
                lines, _ = crack_lines(analysis, params, analysis.probability >= threshold)
                scores[(threshold, width)].add(lines > 0, example.cracks, tolerance_px=2)
            for label, params in (("baseline defaults", {}), ("baseline seam limits lifted", SEAM_LIMITS_LIFTED)):
                predicted = baseline_mask(example.image, params, example.cracks.shape)
                baselines[label].add(predicted, example.cracks, tolerance_px=2)
        print(f"{name} ({len(examples)} train-half images)", flush=True)
        for label, score in baselines.items():
            print(f"  {label:34} F1 {f_measure(score):.3f}", flush=True)
        for (threshold, width), score in scores.items():
            print(
                f"  iiw threshold {threshold:.2f} width {width:4.1f}: P {score.precision:.3f} R {score.recall:.3f} "
                f"F1 {f_measure(score):.3f}",
                flush=True,
            )
    print("done", file=sys.stderr)


if __name__ == "__main__":
    main()
