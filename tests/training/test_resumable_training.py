"""Resumable crack-mask training: a tiny run stopped half-way and resumed ends in exactly the state of the same
run left uninterrupted (deterministic CPU, same seed), and its export gives the network's own output."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnx")

from iiw.pipelines.detect.crackseg import crack_probability  # noqa: E402
from iiw.pipelines.detect.onnx_model import load_model  # noqa: E402
from training.checkpoints import BEST, LAST, PLOT, read_log  # noqa: E402
from training.crack_net import CrackUNet  # noqa: E402
from training.train_crackseg import export, parser, train  # noqa: E402

STEPS = 6


@pytest.fixture(scope="module")
def crack_photos(tmp_path_factory):
    """Twelve 64 x 64 photos of a textured surface with one dark crack each, and their masks, laid out like
    the shared CrackForest folder."""
    root = tmp_path_factory.mktemp("data")
    folder = root / "cfd_crackforest"
    (folder / "images").mkdir(parents=True)
    (folder / "masks").mkdir()
    rng = np.random.default_rng(5)
    for index in range(12):
        image = rng.integers(140, 200, (64, 64, 3), dtype=np.uint8)
        mask = np.zeros((64, 64), np.uint8)
        start, end = rng.integers(0, 64, 2), rng.integers(0, 64, 2)
        cv2.line(mask, tuple(int(v) for v in start), tuple(int(v) for v in end), 255, 2)
        image[mask > 0] = 40
        cv2.imwrite(str(folder / "images" / f"{index:03}.jpg"), image)
        cv2.imwrite(str(folder / "masks" / f"{index:03}.png"), mask)
    return root


def _args(data, folder, *extra):
    return parser().parse_args(
        [
            *("--data", str(data), "--checkpoint-dir", str(folder), "--steps", str(STEPS)),
            *("--widths", "4", "8", "--crop", "32", "--batch", "2", "--threads", "1"),
            *("--log-every", "1", "--val-every", "2", "--checkpoint-every", "2"),
            *extra,
        ]
    )


def _saved(folder):
    return torch.load(folder / LAST, weights_only=False)


def test_a_resumed_run_ends_where_the_uninterrupted_run_ends(crack_photos, tmp_path):
    whole, halves = tmp_path / "whole", tmp_path / "halves"
    assert train(_args(crack_photos, whole)).step == STEPS

    first = train(_args(crack_photos, halves, "--steps-this-run", "3"))
    assert first.step == 3
    assert _saved(halves)["step"] == 3
    second = train(_args(crack_photos, halves, "--resume"))
    assert second.step == STEPS

    expected, resumed = _saved(whole), _saved(halves)
    assert resumed["step"] == expected["step"] == STEPS
    for name, tensor in expected["model"].items():
        assert torch.equal(tensor, resumed["model"][name]), name
    for key, moments in expected["optimiser"]["state"].items():
        assert moments["step"] == resumed["optimiser"]["state"][key]["step"] == STEPS
        assert torch.equal(moments["exp_avg"], resumed["optimiser"]["state"][key]["exp_avg"])
        assert torch.equal(moments["exp_avg_sq"], resumed["optimiser"]["state"][key]["exp_avg_sq"])
    assert resumed["numpy_rng"] == expected["numpy_rng"]
    assert resumed["best_score"] == expected["best_score"]

    # The curves hold every step once, with the same losses and validation scores as the whole run's.
    def curves(folder):
        return [{k: v for k, v in row.items() if k != "seconds"} for row in read_log(folder)]

    assert curves(halves) == curves(whole)
    assert [row["step"] for row in curves(whole) if "loss" in row] == list(range(1, STEPS + 1))
    assert {row["step"] for row in curves(whole) if "val_f1_mean" in row} == {2, 4, 6}
    assert (halves / BEST).is_file() and cv2.imread(str(halves / PLOT)) is not None


def test_resume_refuses_another_configuration_and_a_fresh_run_refuses_an_old_folder(crack_photos, tmp_path):
    folder = tmp_path / "run"
    train(_args(crack_photos, folder, "--steps-this-run", "1"))
    with pytest.raises(SystemExit, match="pass --resume"):
        train(_args(crack_photos, folder))
    with pytest.raises(SystemExit, match="other widths"):
        train(_args(crack_photos, folder, "--resume", "--widths", "4", "8", "16"))


def test_the_export_gives_the_networks_own_probabilities(crack_photos, tmp_path):
    folder = tmp_path / "run"
    train(_args(crack_photos, folder))
    export(folder, tmp_path / "crack.onnx")

    saved = torch.load(folder / BEST, weights_only=False)
    network = CrackUNet(tuple(saved["config"]["widths"]))
    network.load_state_dict(saved["model"])
    network.eval()
    image = cv2.imread(str(crack_photos / "cfd_crackforest" / "images" / "000.jpg"))[..., ::-1].copy()
    with torch.no_grad():
        expected = network(torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255.0)[0, 0].numpy()
    probability = crack_probability(load_model(tmp_path / "crack.onnx", threads=1), image, tile_px=512)
    np.testing.assert_allclose(probability, expected, atol=1e-4)


def test_sample_flights_join_as_one_more_set_split_by_flight(crack_photos, tmp_path):
    from training.train_crackseg import load_sets

    args = _args(crack_photos, tmp_path, "--flights", "4", "--flight-frames", "1")
    train_part, validation_part = load_sets(crack_photos, "train", args), load_sets(crack_photos, "validation", args)
    # 4 flights at a validation share of 0.25: one validates, three train; each gives a line and a zigzag frame.
    assert len(train_part["sample_flights"]) == 6 and len(validation_part["sample_flights"]) == 2
    for image, mask, cracks, look_alikes in train_part["sample_flights"]:
        assert image.shape == (480, 848, 3) and mask.shape == (480, 848)
        assert len(cracks) == mask.sum() > 0 and len(look_alikes) == 0
    seen = {image.tobytes() for image, *_ in train_part["sample_flights"]}
    assert not seen & {image.tobytes() for image, *_ in validation_part["sample_flights"]}
