"""The IIW classifier: backpropagation with momentum learns separable data, the shipped weights load, and the
training script weighs its sources equally."""

from __future__ import annotations

import numpy as np
import pytest

from iiw.pipelines.detect.iiw.classifier import Net, load_net, train
from iiw.pipelines.detect.iiw.features import EXTENDED_FEATURES, PAPER_FEATURES
from iiw.pipelines.errors import PipelineError


def _separable(n=400, seed=0):
    """Two Gaussian clouds in 6-D, 8 standard deviations apart along a random direction; labels by side."""
    direction = np.random.default_rng(42).normal(size=6)
    direction /= np.linalg.norm(direction)
    rng = np.random.default_rng(seed)
    y = (rng.random(n) < 0.3).astype(float)
    x = rng.normal(size=(n, 6)) + np.outer(np.where(y > 0, 4.0, -4.0), direction) + 10.0
    return x, y


def test_a_6_4_1_net_learns_separable_data_and_generalises():
    x, y = _separable()
    net = train(x, y, features=PAPER_FEATURES, hidden=4, epochs=1000)
    assert net.w1.shape == (6, 4) and net.b1.shape == (4,) and net.w2.shape == (4,)
    assert ((net.probability(x) >= 0.5) == (y > 0)).mean() == 1.0
    test_x, test_y = _separable(seed=1)
    assert ((net.probability(test_x) >= 0.5) == (test_y > 0)).mean() >= 0.99


def test_momentum_speeds_up_learning():
    x, y = _separable()

    def loss(net):
        p = np.clip(net.probability(x), 1e-9, 1 - 1e-9)
        return -np.mean(y * np.log(p) + (1 - y) * np.log(1 - p))

    with_momentum = train(x, y, features=PAPER_FEATURES, hidden=4, epochs=60, momentum=0.9)
    without = train(x, y, features=PAPER_FEATURES, hidden=4, epochs=60, momentum=0.0)
    assert loss(with_momentum) < loss(without)


def test_xor_needs_the_hidden_layer_and_gets_it():
    rng = np.random.default_rng(3)
    x = rng.uniform(-1, 1, (600, 2))
    y = ((x[:, 0] > 0) ^ (x[:, 1] > 0)).astype(float)
    net = train(x, y, features=("a", "b"), hidden=4, epochs=3000, learning_rate=2.0)
    assert ((net.probability(x) >= 0.5) == (y > 0)).mean() > 0.9


def test_one_class_only_is_refused():
    with pytest.raises(PipelineError, match="both"):
        train(np.zeros((5, 6)), np.zeros(5), features=PAPER_FEATURES, hidden=4)


def test_weights_round_trip_through_json_and_the_shipped_ones_load(tmp_path):
    x, y = _separable()
    net = train(x, y, features=PAPER_FEATURES, hidden=4, epochs=50)
    from training.train_iiw_classifier import save_nets

    path = tmp_path / "weights.json"
    save_nets({"paper": net}, path, provenance={"test": True})
    loaded = load_net("paper", path)
    np.testing.assert_allclose(loaded.probability(x), net.probability(x))
    with pytest.raises(PipelineError, match="no net named"):
        load_net("other", path)
    paper, extended = load_net("paper"), load_net("extended")
    assert isinstance(paper, Net) and paper.features == PAPER_FEATURES and paper.w1.shape == (6, 4)
    assert extended.features == EXTENDED_FEATURES and extended.w1.shape[0] == len(EXTENDED_FEATURES)


def test_every_training_source_weighs_the_same_and_within_it_cracks_weigh_the_crack_share():
    from training.train_iiw_classifier import CRACK_SHARE, loss_weights

    assert CRACK_SHARE == 0.3
    # Source "big": one crack edge of 10 px, non-cracks of 30 and 10 px; source "small": cracks of 5 and 5 px, one
    # non-crack of 100 px. Each source is half the loss, 0.3 of that its cracks, split by pixel count.
    pixels = np.array([10.0, 30.0, 10.0, 5.0, 5.0, 100.0])
    y = np.array([1.0, 0.0, 0.0, 1.0, 1.0, 0.0])
    source = np.array(["big", "big", "big", "small", "small", "small"])
    expected = [0.5 * 0.3, 0.5 * 0.7 * 0.75, 0.5 * 0.7 * 0.25, 0.5 * 0.3 * 0.5, 0.5 * 0.3 * 0.5, 0.5 * 0.7]
    np.testing.assert_allclose(loss_weights(pixels, y, source), expected)
    # A source with no crack edges keeps only its non-crack share; nothing divides by zero.
    np.testing.assert_allclose(
        loss_weights(np.array([4.0, 4.0]), np.array([0.0, 1.0]), np.array(["a", "b"])), [0.5 * 0.7, 0.5 * 0.3]
    )
