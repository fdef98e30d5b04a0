"""The shipped ONNX models load through their detectors and find defects and cracks in shared photos they were
never trained on (aircraft_skin_ih_valid; the test part of the crack-mask sets). Skipped without shared data."""

from __future__ import annotations

import numpy as np
import pytest

from iiw.pipelines import registry
from iiw.pipelines.detect.box_evaluation import box_iou
from iiw.pipelines.detect.evaluation import PixelScore
from iiw.pipelines.detect.onnx_model import SHIPPED_MODELS, class_names, load_model
from iiw.pipelines.recordings.images import load_still
from tests.conftest import shared_data
from training.crack_sets import crack_sets
from training.skin_data import CLASS_NAMES, image_paths, read_labels


def test_the_shipped_defect_models_carry_their_classes_and_are_small():
    for name in ("skin_defects_se.onnx", "skin_defects_plain.onnx"):
        path = SHIPPED_MODELS / name
        assert path.stat().st_size <= 15e6
        model = load_model(path, threads=1)
        assert class_names(model) == list(CLASS_NAMES)
        assert model.input_hw is None and model.metadata["imgsz"][0] > 0


def test_the_default_yolo_model_finds_missing_rivet_heads_in_validation_photos():
    # Missing heads are the class the shipped model has learnt (AP50 about 0.2 over the whole validation set);
    # its cracks and dents are not good enough to test (see pipelines/models/skin_defects.md).
    valid = shared_data("aircraft_skin_ih_valid")
    yolo = registry.get("detector", "yolo")
    params = yolo.validate({})  # the shipped model at its defaults (confidence 0.25)
    missing_head = CLASS_NAMES.index("missing-head")
    # The first 12 validation photos (never trained on) with a labelled missing head, in name order.
    chosen = [
        p for p in image_paths(valid) if (read_labels(valid / "labels" / f"{p.stem}.txt")[:, 0] == missing_head).any()
    ][:12]
    found = labelled = reported = 0
    for path in chosen:
        image = load_still(path)
        height, width = image.shape[:2]
        labels = read_labels(valid / "labels" / f"{path.stem}.txt")
        truth = labels[labels[:, 0] == missing_head, 1:] * [width, height, width, height]
        detections = yolo.run(image, params).detections
        assert all(
            d.kind in CLASS_NAMES and d.mask.shape == (d.bbox[3] - d.bbox[1], d.bbox[2] - d.bbox[0]) for d in detections
        )
        boxes = np.array([d.bbox for d in detections if d.kind == "missing-head"], dtype=float).reshape(-1, 4)
        labelled += len(truth)
        reported += len(boxes)
        if len(boxes):
            found += int((box_iou(truth, boxes).max(axis=1) >= 0.3).sum())
    # Measured: 18 of 21 found with 38 detections of any class in all.
    assert found >= 0.6 * labelled, f"found {found} of {labelled} labelled missing heads"
    assert reported <= 4 * labelled


def test_the_shipped_crack_mask_model_beats_the_baseline_on_unseen_crack_photos():
    cfd = crack_sets(shared_data("cfd_crackforest").parent)["cfd_crackforest"]["test"][:4]
    scores = {"crackseg": PixelScore(), "baseline": PixelScore()}
    lifted = {"max_span_fraction": 1.0, "max_length_px": 5000.0, "straight_line_px": 5000.0}
    for item in cfd:
        image, expected = item.load()
        for name, params in (("crackseg", {}), ("baseline", lifted)):
            predicted = np.zeros(expected.shape, dtype=bool)
            for detection in registry.get("detector", name).run(image, params).detections:
                predicted |= detection.full_mask(*expected.shape)
            scores[name].add(predicted, expected, tolerance_px=2)

    def f1(score: PixelScore) -> float:
        return 2 * score.precision * score.recall / max(score.precision + score.recall, 1e-9)

    assert f1(scores["crackseg"]) > max(0.5, f1(scores["baseline"]))


@pytest.mark.parametrize("name", ["yolo", "crackseg"])
def test_shipped_models_run_on_a_flat_grey_image_without_false_alarms(name):
    output = registry.get("detector", name).run(np.full((480, 640, 3), 128, np.uint8), {})
    assert output.detections == () and output.rivets == ()
