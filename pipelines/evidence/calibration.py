"""The calibration model: logistic regression on a finding's evidence features, giving the probability that it
is a real defect. Its weights are fitted by training/fit_calibration.py and shipped as calibration.json."""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from importlib import resources

import numpy as np

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.evidence.features import FEATURE_NAMES

CALIBRATION_FILE = "calibration.json"


@dataclass(frozen=True)
class CalibrationModel:
    """p = 1 / (1 + exp(-(bias + weights . (features - mean) / scale))).

    features: the names of the features in order (FEATURE_NAMES). mean, scale, weights: (F,) float64.
    fitted_on: what it was fitted on. report_threshold: the reporting threshold the fit chose on the same findings
    (training/fit_calibration.py: the one that best serves an inspector, recall weighted above precision);
    LocalizationParams.report_threshold defaults to it.
    """

    features: tuple[str, ...]
    mean: np.ndarray
    scale: np.ndarray
    weights: np.ndarray
    bias: float
    fitted_on: str = ""
    report_threshold: float = 0.5

    def probability(self, features: np.ndarray) -> np.ndarray:
        """(N, F) or (F,) features -> (N,) or () probabilities in (0, 1)."""
        x = (np.asarray(features, dtype=np.float64) - self.mean) / self.scale
        return 1.0 / (1.0 + np.exp(-(x @ self.weights + self.bias)))

    def to_json(self) -> dict:
        return {
            "features": list(self.features),
            "mean": [float(v) for v in self.mean],
            "scale": [float(v) for v in self.scale],
            "weights": [float(v) for v in self.weights],
            "bias": float(self.bias),
            "fitted_on": self.fitted_on,
            "report_threshold": float(self.report_threshold),
        }

    @classmethod
    def of_json(cls, record: dict) -> CalibrationModel:
        if tuple(record.get("features", ())) != FEATURE_NAMES:
            raise ParameterError(
                f"the calibration model reads features {record.get('features')}, not {list(FEATURE_NAMES)}: "
                "refit it with training/fit_calibration.py"
            )
        return cls(
            features=FEATURE_NAMES,
            mean=np.asarray(record["mean"], dtype=np.float64),
            scale=np.asarray(record["scale"], dtype=np.float64),
            weights=np.asarray(record["weights"], dtype=np.float64),
            bias=float(record["bias"]),
            fitted_on=str(record.get("fitted_on", "")),
            report_threshold=float(record.get("report_threshold", 0.5)),
        )


@cache
def load_calibration() -> CalibrationModel:
    """The shipped calibration model."""
    text = resources.files("iiw.pipelines.evidence").joinpath(CALIBRATION_FILE).read_text(encoding="utf-8")
    return CalibrationModel.of_json(json.loads(text))
