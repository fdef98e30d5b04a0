"""The IIW detector as a registered detector: its parameter model and sliders, its inputs (one image or a sweep),
its scope, and `iiw detect --detector iiw` on an image and on a sweep written by `iiw sample-sweep`, with masks."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from iiw.pipelines import registry
from iiw.pipelines.detect.evaluation import within
from iiw.pipelines.detect.iiw.detector import IIWParams
from iiw.pipelines.errors import ParameterError
from iiw.pipelines.sample.sweep import generate_sweep

SLIDERS = {
    "min_edge_length_px",
    "max_arc_fit_error_px",
    "roi_offset_px",
    "max_link_angle_deg",
    "threshold_percentile",
    "classifier_threshold",
}


def test_the_registry_entry_exposes_one_parameter_model_with_the_papers_sliders():
    entry = registry.get("detector", "iiw")
    assert entry.params_model is IIWParams
    properties = entry.schema()["properties"]
    for name in SLIDERS:
        assert properties[name]["widget"] == "slider", name
    assert properties["scope"]["enum"] == ["rivets", "image"] and properties["scope"]["default"] == "rivets"
    assert IIWParams().min_edge_length_px == 10.0
    for bad in ({"roi_offset_px": 0}, {"scope": "everywhere"}, {"classifier_threshold": 2}, {"nope": 1}):
        with pytest.raises(ParameterError):
            entry.validate(bad)


def _crack_photo(seed=0) -> tuple[np.ndarray, np.ndarray]:
    """A concrete-like textured surface with a dark wandering crack 2 px wide, and the crack's pixels."""
    rng = np.random.default_rng(seed)
    texture = cv2.GaussianBlur(rng.normal(0, 1, (200, 260)).astype(np.float32), (0, 0), 1.2)
    image = 140 + 8 * texture / texture.std()
    crack = np.zeros(image.shape, np.uint8)
    points = np.array([[20, 40], [80, 70], [130, 60], [190, 120], [240, 150]], np.int32)
    cv2.polylines(crack, [points], False, 1, 2)
    image[crack > 0] -= 60
    return np.clip(image, 0, 255).astype(np.uint8), crack.astype(bool)


def test_a_crack_on_a_textured_surface_is_found_with_the_whole_image_scope():
    image, crack = _crack_photo()
    found_here = registry.get("detector", "iiw").run(image, {"scope": "image"})
    detections = found_here.detections
    assert detections and all(d.kind == "crack" and 0 < d.confidence <= 1 for d in detections)
    found = np.zeros(crack.shape, bool)
    for d in detections:
        assert d.mask.shape == (d.bbox[3] - d.bbox[1], d.bbox[2] - d.bbox[0])
        found |= d.full_mask(*crack.shape)
    # Measured 0.79 of the crack's pixels within 2 px of a reported one, 0.9 of the reported pixels on the crack.
    assert within(found, 2)[crack].mean() >= 0.7
    assert (found & within(crack, 2)).sum() >= 0.6 * found.sum()
    # No rivets in a concrete photo: the rivet scope searches nothing.
    assert found_here.rivets == ()
    assert registry.get("detector", "iiw").run(image, {"scope": "rivets"}).detections == ()


def test_inputs_one_image_grey_colour_sweep_and_bad_ones():
    image, _ = _crack_photo()
    entry = registry.get("detector", "iiw")

    def run(image, params=None):
        return entry.run(image, params).detections

    grey = [d.bbox for d in run(image, {"scope": "image"})]
    assert [d.bbox for d in run(np.dstack([image] * 3), {"scope": "image"})] == grey
    assert [d.bbox for d in run(image.astype(np.uint16) * 257, {"scope": "image"})] == grey
    # A sweep of identical images is that image.
    assert [d.bbox for d in run(np.stack([image] * 3), {"scope": "image"})] == grey
    assert run(np.zeros((1, 1), np.uint8)) == ()
    for bad, problem in (
        (np.zeros((9, 9), np.float32), "dtype"),
        ([[1]], "numpy array"),
        (np.zeros((2, 9, 9, 4), np.uint8), "sweep"),
    ):
        with pytest.raises(ParameterError, match=problem):
            run(bad)


def _iiw(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("IIW_")}
    env["IIW_DATA_DIR"] = str(cwd / "data")
    return subprocess.run(
        [sys.executable, "-m", "iiw.server.cli", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        cwd=Path(__file__).resolve().parents[2],
    )


@pytest.mark.slow
def test_iiw_detect_on_an_image_and_on_a_sweep_writes_json_and_masks(tmp_path):
    image, crack = _crack_photo()
    photo = tmp_path / "photo.png"
    cv2.imwrite(str(photo), image)
    result = _iiw(
        "detect",
        str(photo),
        "--detector",
        "iiw",
        "--params",
        '{"scope": "image"}',
        "--masks",
        str(tmp_path / "masks"),
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    entry = json.loads(result.stdout)["results"][0]
    assert entry["width"] == 260 and entry["height"] == 200 and entry["detections"]
    mask = cv2.imread(str(tmp_path / "masks" / "photo.png"), cv2.IMREAD_GRAYSCALE) > 0
    assert within(mask, 2)[crack].mean() >= 0.7

    written = _iiw("sample-sweep", str(tmp_path / "sweep"), "--seed", "4", cwd=tmp_path)
    assert written.returncode == 0, written.stderr
    sweep = generate_sweep(seed=4)
    truth = json.loads((tmp_path / "sweep" / "ground_truth.json").read_text())
    assert len(truth["cracks"]) == len(sweep.cracks) and len(truth["images"]) == 8
    paths = [str(tmp_path / "sweep" / name) for name in truth["images"]]
    assert np.array_equal(cv2.imread(paths[3])[..., ::-1], sweep.images[3])
    swept = _iiw("detect", *paths, "--detector", "iiw", "--sweep", "--masks", str(tmp_path / "swept"), cwd=tmp_path)
    assert swept.returncode == 0, swept.stderr
    results = json.loads(swept.stdout)["results"]
    assert len(results) == len(paths) and all(r["detections"] == results[0]["detections"] for r in results)
    mask = cv2.imread(str(tmp_path / "swept" / Path(paths[0]).name), cv2.IMREAD_GRAYSCALE) > 0
    assert within(mask, 2)[sweep.crack_mask].mean() >= 0.6
    assert within(mask, 2)[sweep.scratch_mask].mean() <= 0.1

    cv2.imwrite(str(tmp_path / "small.png"), image[:50, :50])
    mixed = _iiw("detect", paths[0], str(tmp_path / "small.png"), "--detector", "iiw", "--sweep", cwd=tmp_path)
    assert mixed.returncode == 2 and "one size" in mixed.stderr and "Traceback" not in mixed.stderr
