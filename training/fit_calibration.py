"""Fit the calibration model of finding confidence and write pipelines/evidence/calibration.json.

    nice -n 10 .venv/bin/python training/fit_calibration.py [--seeds 1 ... 12 21 ... 40] [--steps 1 2] [--cache DIR]

Logistic regression (Newton's method, a small L2 penalty, numpy only) of "the finding is real" on each finding's
evidence features (pipelines.evidence.features), over the findings of the sample flights of the development
seeds given (training/calibration_data.py: each flight detected and located once, cached; about a minute a
flight on 2 cores the first time), each flight whole and, with --steps 1 2, also as every second frame of it, so
that the model knows short flights as well as long ones. Held-out seeds (9001 and up) are refused: no fit may
look at them.
benchmarks/calibration.py checks the model on seeds 13-20, which no fit looks at either.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from iiw.pipelines.evidence.calibration import CALIBRATION_FILE, CalibrationModel  # noqa: E402
from iiw.pipelines.evidence.features import FEATURE_NAMES  # noqa: E402
from training.calibration_data import (  # noqa: E402
    DETECTOR,
    add_flight_set_arguments,
    every_nth,
    labelled_findings,
    located_flight,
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


def fit_model(features: np.ndarray, real: np.ndarray, *, fitted_on: str) -> CalibrationModel:
    mean = features.mean(axis=0)
    scale = features.std(axis=0)
    scale = np.where(scale > 1e-9, scale, 1.0)
    weights, bias = fit_logistic((features - mean) / scale, real.astype(np.float64))
    return CalibrationModel(
        features=FEATURE_NAMES, mean=mean, scale=scale, weights=weights, bias=bias, fitted_on=fitted_on
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_flight_set_arguments(parser, seeds=FIT_SEEDS)
    parser.add_argument("--output", type=Path, default=ROOT / "pipelines" / "evidence" / CALIBRATION_FILE)
    args = parser.parse_args(argv)
    held_out = [s for s in args.seeds if s >= FIRST_HELD_OUT_SEED]
    if held_out:
        parser.error(f"seeds {held_out} are held out for the final check; fit on development seeds only")
    flights = [located_flight(s, frames=args.frames, cache_dir=args.cache) for s in args.seeds]
    data = pooled([labelled_findings(every_nth(flight, step)) for flight in flights for step in args.steps])
    seeds = " ".join(map(str, sorted(args.seeds)))
    steps = [step for step in args.steps if step != 1]
    thinned = f", and each as every n-th frame of it for n = {' '.join(map(str, steps))}" if steps else ""
    model = fit_model(
        data.features,
        data.real,
        fitted_on=f"{len(data.real)} findings ({int(data.real.sum())} real) of the {DETECTOR} detector on "
        f"{len(args.seeds)} sample flights of seeds {seeds}, {args.frames} frames each{thinned}",
    )
    args.output.write_text(json.dumps(model.to_json(), indent=2) + "\n", encoding="utf-8")
    print(model.fitted_on)
    for name, weight in zip(FEATURE_NAMES, model.weights, strict=True):
        print(f"  {name:24s} {weight:+.3f}")
    print(f"  {'bias':24s} {model.bias:+.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
