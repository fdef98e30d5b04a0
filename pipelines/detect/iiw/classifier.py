"""The crack/non-crack classifier (paper section V.C.1.f): a neural net trained by backpropagation with momentum.

The paper's net has 6 inputs, one hidden layer of 4 sigmoid units and one sigmoid output. The same code
trains the extended net (more inputs, a hidden layer of 12) on the extended features. Inputs are standardised
with the training set's mean and spread, kept with the weights. Numpy only: a training run takes a minute or two.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iiw.pipelines.errors import PipelineError

WEIGHTS_PATH = Path(__file__).with_name("classifier_weights.json")


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(x, -40.0, 40.0)))


@dataclass
class Net:
    """A one-hidden-layer sigmoid net. w1 (F, H), b1 (H,), w2 (H,), b2 scalar; mean, scale (F,) standardise inputs."""

    features: tuple[str, ...]
    w1: np.ndarray
    b1: np.ndarray
    w2: np.ndarray
    b2: float
    mean: np.ndarray
    scale: np.ndarray

    def probability(self, x: np.ndarray) -> np.ndarray:
        """(N,) probability of 'crack' for (N, F) feature rows."""
        hidden = _sigmoid(((x - self.mean) / self.scale) @ self.w1 + self.b1)
        return _sigmoid(hidden @ self.w2 + self.b2)

    def to_json(self) -> dict:
        return {
            "features": list(self.features),
            "w1": self.w1.tolist(),
            "b1": self.b1.tolist(),
            "w2": self.w2.tolist(),
            "b2": float(self.b2),
            "mean": self.mean.tolist(),
            "scale": self.scale.tolist(),
        }

    @classmethod
    def from_json(cls, data: dict) -> Net:
        return cls(
            tuple(data["features"]),
            np.array(data["w1"]),
            np.array(data["b1"]),
            np.array(data["w2"]),
            float(data["b2"]),
            np.array(data["mean"]),
            np.array(data["scale"]),
        )


def train(
    x: np.ndarray,
    y: np.ndarray,
    *,
    features: tuple[str, ...],
    hidden: int,
    epochs: int = 1000,
    learning_rate: float = 0.5,
    momentum: float = 0.9,
    seed: int = 0,
    sample_weight: np.ndarray | None = None,
) -> Net:
    """Backpropagation with momentum, full batch, on the cross-entropy of (N, F) rows `x` and (N,) 0/1 labels `y`.

    sample_weight: (N,) weight of each row in the loss (default equal); the training script weighs each edge by
    its pixel count, so the net is trained for the crack pixels it reports, which is how it is scored.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if len(x) == 0 or y.min() == y.max():
        raise PipelineError("classifier training needs examples of both cracks and non-cracks")
    rng = np.random.default_rng(seed)
    mean, scale = x.mean(axis=0), x.std(axis=0)
    scale[scale < 1e-9] = 1.0
    z = (x - mean) / scale
    weight = np.ones(len(y)) if sample_weight is None else np.asarray(sample_weight, dtype=np.float64)
    weight = weight / weight.sum()
    w1 = rng.normal(0.0, 1.0 / np.sqrt(x.shape[1]), (x.shape[1], hidden))
    b1 = np.zeros(hidden)
    w2 = rng.normal(0.0, 1.0 / np.sqrt(hidden), hidden)
    b2 = 0.0
    velocity_w1, velocity_b1, velocity_w2, velocity_b2 = np.zeros_like(w1), np.zeros_like(b1), np.zeros_like(w2), 0.0
    for _ in range(epochs):
        h = _sigmoid(z @ w1 + b1)
        p = _sigmoid(h @ w2 + b2)
        # d(weighted cross-entropy)/d(output pre-activation) is weight * (p - y) for a sigmoid output.
        delta_out = weight * (p - y)
        grad_w2 = h.T @ delta_out
        grad_b2 = delta_out.sum()
        delta_hidden = np.outer(delta_out, w2) * h * (1.0 - h)
        grad_w1 = z.T @ delta_hidden
        grad_b1 = delta_hidden.sum(axis=0)
        velocity_w1 = momentum * velocity_w1 - learning_rate * grad_w1
        velocity_b1 = momentum * velocity_b1 - learning_rate * grad_b1
        velocity_w2 = momentum * velocity_w2 - learning_rate * grad_w2
        velocity_b2 = momentum * velocity_b2 - learning_rate * grad_b2
        w1 = w1 + velocity_w1
        b1 = b1 + velocity_b1
        w2 = w2 + velocity_w2
        b2 = b2 + velocity_b2
    return Net(tuple(features), w1, b1, w2, float(b2), mean, scale)


_LOADED: dict[Path, dict[str, Net]] = {}


def load_net(name: str, path: Path = WEIGHTS_PATH) -> Net:
    """The shipped net `name` ('paper' or 'extended'), read once per process."""
    if path not in _LOADED:
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as error:
            raise PipelineError(f"the IIW classifier weights {path} cannot be read: {error}") from None
        _LOADED[path] = {key: Net.from_json(value) for key, value in data["nets"].items()}
    try:
        return _LOADED[path][name]
    except KeyError:
        raise PipelineError(f"the IIW classifier weights {path} hold no net named {name!r}") from None
