"""Calibration benchmark: is a finding's confidence the probability that it is real?

    nice -n 10 .venv/bin/python benchmarks/calibration.py [--seeds 13 ... 20] [--shapes 20 40] [--cache DIR]

The shipped calibration model (pipelines/evidence/calibration.json, fitted by training/fit_calibration.py on
other seeds) is checked on the findings of sample flights of development seeds it was not fitted on
(training/calibration_data.py: the default pipeline, fused, each finding labelled real within 20 mm of a true
defect's line), each seed flown short, long and dense over the same path, pooled and per flight shape (a denser
flight must not make false findings look real).
Prints and writes the reliability diagram (per confidence bin: findings, mean confidence, share real), the
expected calibration error, and precision and recall at the reporting threshold (and, for the calibrated
confidence, at the other candidate thresholds), for the calibrated confidence and, beside it, for the detections'
maximum score that was the confidence before. Writes benchmarks/results/calibration.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from datetime import date
from pathlib import Path

import numpy as np
from machine import machine_description

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from iiw.pipelines.evidence import load_calibration  # noqa: E402
from iiw.pipelines.geometry.params import DEFAULT_LOCALIZATION  # noqa: E402
from training.calibration_data import add_flight_set_arguments, flights_of, labelled_findings, pooled  # noqa: E402

BINS = 10
# The thresholds the reporting threshold is chosen among: precision and recall of the calibrated confidence at each.
CANDIDATE_THRESHOLDS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8)


def reliability(confidence: np.ndarray, real: np.ndarray) -> tuple[list[dict], float]:
    """Per equal-width confidence bin: count, mean confidence, share real; and the expected calibration error
    (the count-weighted mean |share real - mean confidence| over the bins)."""
    edges = np.linspace(0.0, 1.0, BINS + 1)
    which = np.clip(np.digitize(confidence, edges[1:-1]), 0, BINS - 1)
    rows, error = [], 0.0
    for b in range(BINS):
        inside = which == b
        if not inside.any():
            continue
        mean, share = float(confidence[inside].mean()), float(real[inside].mean())
        error += inside.sum() / len(confidence) * abs(share - mean)
        rows.append(
            {
                "bin": [round(edges[b], 2), round(edges[b + 1], 2)],
                "findings": int(inside.sum()),
                "mean": mean,
                "real": share,
            }
        )
    return rows, float(error)


def at_threshold(confidence: np.ndarray, real: np.ndarray, threshold: float) -> dict:
    reported = confidence >= threshold
    return {
        "threshold": threshold,
        "reported": int(reported.sum()),
        "precision": float(real[reported].mean()) if reported.any() else float("nan"),
        "recall": float(real[reported].sum() / max(real.sum(), 1)),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_flight_set_arguments(parser, seeds=list(range(13, 21)))
    parser.add_argument("--output", type=Path, default=ROOT / "benchmarks" / "results" / "calibration.json")
    args = parser.parse_args(argv)
    model = load_calibration()
    by_shape = {
        name: pooled([labelled_findings(f) for f in flights_of(args.seeds, shapes=[name], cache_dir=args.cache)])
        for name in args.shapes
    }
    data = pooled(list(by_shape.values()))
    calibrated = model.probability(data.features)
    threshold = DEFAULT_LOCALIZATION.report_threshold
    result = {"date": date.today().isoformat(), "machine": machine_description(), "seeds": args.seeds}
    result["shapes"] = args.shapes
    result["fitted_on"] = model.fitted_on
    result["findings"], result["real"] = len(data.real), int(data.real.sum())
    for name, confidence in (("calibrated", calibrated), ("detector_maximum", data.detector_confidence)):
        rows, error = reliability(confidence, data.real)
        result[name] = {
            "expected_calibration_error": error,
            "reliability": rows,
            "at_threshold": at_threshold(confidence, data.real, threshold),
        }
        print(f"{name}: ECE {error:.3f}; at {threshold}: {result[name]['at_threshold']}")
        if name == "calibrated":
            result[name]["thresholds"] = [at_threshold(confidence, data.real, t) for t in CANDIDATE_THRESHOLDS]
            result[name]["by_frames"] = {}
            for frames, part in by_shape.items():
                part_confidence = model.probability(part.features)
                result[name]["by_frames"][frames] = {
                    "findings": len(part.real),
                    "real": int(part.real.sum()),
                    "expected_calibration_error": reliability(part_confidence, part.real)[1],
                    "at_threshold": at_threshold(part_confidence, part.real, threshold),
                }
                print(f"  {frames} frames: {result[name]['by_frames'][frames]}")
        for row in rows:
            print(
                f"  {row['bin'][0]:.1f}-{row['bin'][1]:.1f}  {row['findings']:4d}  mean {row['mean']:.2f}  real {row['real']:.2f}"
            )
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
