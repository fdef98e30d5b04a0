"""Fit the calibration model of finding confidence and write pipelines/evidence/calibration.json.

    nice -n 10 .venv/bin/python training/fit_calibration.py [--seeds 1 ... 12 21 ... 40] [--shapes 20 40] [--cache DIR]

Logistic regression (Newton's method, a small L2 penalty, numpy only) of "the finding is real" on each finding's
evidence features (pipelines.evidence.features), over the findings of the sample flights of the development
seeds given, each flown short, long and dense (training/calibration_data.py: each flight run through the default
pipeline once, cached; about two minutes a seed on 2 cores the first time), so that the model knows short flights
as well as long ones. The reporting threshold is chosen on the same findings (choose_threshold) and shipped with
the weights. Held-out seeds (9001 and up) are refused: no fit may look at them.
benchmarks/calibration.py checks the model on seeds 13-20, which no fit looks at either.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from iiw.pipelines.evidence.calibration import CALIBRATION_FILE, CalibrationModel  # noqa: E402
from iiw.pipelines.evidence.features import FEATURE_NAMES  # noqa: E402
from training.calibration_data import (  # noqa: E402
    FLIGHT_SHAPES,
    add_flight_set_arguments,
    flights_of,
    labelled_findings,
    pooled,
)

ROOT = Path(__file__).resolve().parents[1]
FIRST_HELD_OUT_SEED = 9001
# The development seeds the shipped model is fitted on; 13-20 are kept for benchmarks/calibration.py.
FIT_SEEDS = [*range(1, 13), *range(21, 41)]
# Penalty on the squared standardised weights: keeps a feature that separates the fit set perfectly from an
# infinite weight.
L2_PENALTY = 1.0
_NEWTON_STEPS = 50
# The reporting threshold maximises F1 on the fit findings. F2 (recall weighted twice) chose 0.32 there, but on the
# check seeds 13-20 (benchmarks/calibration.py) 0.3 bought 3 % more recall for 11 % less precision than 0.5, since
# the fit's own findings flatter it, and it let more false findings through on the real TUM office recordings.
THRESHOLD_BETA = 1.0
_CANDIDATE_THRESHOLDS = np.round(np.arange(0.05, 0.951, 0.01), 2)


def fit_logistic(x: np.ndarray, y: np.ndarray, *, penalty: float = L2_PENALTY) -> tuple[np.ndarray, float]:
    """Weights (F,) and bias maximising the log-likelihood of labels y (N,) in {0, 1} given standardised features
    x (N, F), minus penalty/2 |weights|^2 (the bias is not penalised)."""
    design = np.column_stack([x, np.ones(len(x))])
    beta = np.zeros(design.shape[1])
    ridge = np.diag([penalty] * x.shape[1] + [0.0])
    for _ in range(_NEWTON_STEPS):
        p = 1.0 / (1.0 + np.exp(-(design @ beta)))
        gradient = design.T @ (y - p) - ridge @ beta
        hessian = (design * (p * (1 - p))[:, None]).T @ design + ridge
        step = np.linalg.solve(hessian, gradient)
        beta += step
        if np.max(np.abs(step)) < 1e-10:
            break
    return beta[:-1], float(beta[-1])


def choose_threshold(probability: np.ndarray, real: np.ndarray, *, beta: float = THRESHOLD_BETA) -> float:
    """The threshold among 0.05, 0.06 ... 0.95 whose reported findings (probability at or above it) give the
    highest F-beta against the labels `real` (N,) bool; of equal ones, the highest threshold."""
    total_real = int(np.count_nonzero(real))
    best, best_score = 0.5, -1.0
    for threshold in _CANDIDATE_THRESHOLDS:
        reported = probability >= threshold
        hits = int(np.count_nonzero(reported & real))
        if hits == 0:
            continue
        precision, recall = hits / int(np.count_nonzero(reported)), hits / total_real
        score = (1 + beta**2) * precision * recall / (beta**2 * precision + recall)
        if score >= best_score:
            best, best_score = float(threshold), score
    return best


def fit_model(features: np.ndarray, real: np.ndarray, *, fitted_on: str) -> CalibrationModel:
    mean = features.mean(axis=0)
    scale = features.std(axis=0)
    scale = np.where(scale > 1e-9, scale, 1.0)
    weights, bias = fit_logistic((features - mean) / scale, real.astype(np.float64))
    model = CalibrationModel(
        features=FEATURE_NAMES, mean=mean, scale=scale, weights=weights, bias=bias, fitted_on=fitted_on
    )
    return replace(model, report_threshold=choose_threshold(model.probability(features), real))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_flight_set_arguments(parser, seeds=FIT_SEEDS)
    parser.add_argument("--output", type=Path, default=ROOT / "pipelines" / "evidence" / CALIBRATION_FILE)
    args = parser.parse_args(argv)
    held_out = [s for s in args.seeds if s >= FIRST_HELD_OUT_SEED]
    if held_out:
        parser.error(f"seeds {held_out} are held out for the final check; fit on development seeds only")
    flights = flights_of(args.seeds, shapes=args.shapes, cache_dir=args.cache)
    data = pooled([labelled_findings(flight) for flight in flights])
    seeds = " ".join(map(str, sorted(args.seeds)))
    shapes = ", ".join(
        f"{FLIGHT_SHAPES[n].frames} frames at {FLIGHT_SHAPES[n].frame_rate_hz:g} Hz" for n in args.shapes
    )
    model = fit_model(
        data.features,
        data.real,
        fitted_on=f"{len(data.real)} findings ({int(data.real.sum())} real) of the default pipeline on "
        f"{len(flights)} sample flights: seeds {seeds}, each flown as {shapes}",
    )
    args.output.write_text(json.dumps(model.to_json(), indent=2) + "\n", encoding="utf-8")
    print(model.fitted_on)
    for name, weight in zip(FEATURE_NAMES, model.weights, strict=True):
        print(f"  {name:24s} {weight:+.3f}")
    print(f"  {'bias':24s} {model.bias:+.3f}")
    print(f"reporting threshold (F{THRESHOLD_BETA:g} on the fit findings): {model.report_threshold:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
