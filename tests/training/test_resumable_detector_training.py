"""Resumable defect-detector training: a run cut in two (stopped mid-epoch, then resumed) ends in exactly the
state of the same run left uninterrupted, on a tiny synthetic set of photos with YOLO box labels."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from training.checkpoints import LAST, read_log  # noqa: E402
from training.train_detector import parser, train  # noqa: E402

SIZE = 64


@pytest.fixture(scope="module")
def skin_photos(tmp_path_factory):
    """Train (12) and validation (4) photos, each with one dark box labelled crack (class 0) or dent (1)."""
    root = tmp_path_factory.mktemp("skin")
    rng = np.random.default_rng(7)
    for part, count in (("aircraft_skin_ih_train", 12), ("aircraft_skin_ih_valid", 4)):
        (root / part / "images").mkdir(parents=True)
        (root / part / "labels").mkdir()
        for index in range(count):
            image = np.full((96, 96, 3), 180, np.uint8)
            x0, y0 = rng.integers(5, 50, 2)
            side = int(rng.integers(12, 40))
            image[y0 : y0 + side, x0 : x0 + side] = 60
            cv2.imwrite(str(root / part / "images" / f"{index:03}.jpg"), image)
            cx, cy, w = (x0 + side / 2) / 96, (y0 + side / 2) / 96, side / 96
            (root / part / "labels" / f"{index:03}.txt").write_text(f"{index % 2} {cx} {cy} {w} {w}\n")
    return root


def _args(data, folder, *extra):
    return parser().parse_args(
        [
            *("--data", str(data), "--checkpoint-dir", str(folder), "--epochs", "2", "--size", str(SIZE)),
            *("--batch", "4", "--threads", "1", "--log-every", "1", "--checkpoint-every", "2", "--val-images", "4"),
            *extra,
        ]
    )


def test_a_resumed_detector_run_ends_where_the_uninterrupted_run_ends(skin_photos, tmp_path):
    whole, halves = tmp_path / "whole", tmp_path / "halves"
    assert train(_args(skin_photos, whole)).step == 6  # 12 photos / batch 4 = 3 steps per epoch, 2 epochs

    assert train(_args(skin_photos, halves, "--steps-this-run", "4")).step == 4  # stopped inside epoch 2
    assert train(_args(skin_photos, halves, "--resume")).step == 6

    expected = torch.load(whole / LAST, weights_only=False)
    resumed = torch.load(halves / LAST, weights_only=False)
    for name, tensor in expected["model"].items():
        assert torch.equal(tensor, resumed["model"][name]), name
    for key, moments in expected["optimiser"]["state"].items():
        assert torch.equal(moments["exp_avg_sq"], resumed["optimiser"]["state"][key]["exp_avg_sq"])
    assert resumed["numpy_rng"] == expected["numpy_rng"]

    def curves(folder):
        return [{k: v for k, v in row.items() if k != "seconds"} for row in read_log(folder)]

    assert curves(halves) == curves(whole)
    assert [row["step"] for row in curves(whole) if "val_map50" in row] == [3, 6]  # after each epoch
