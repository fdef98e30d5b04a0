"""The onnxruntime YOLO detector: layouts decoded from hand-made tensors, NMS on known boxes, the letterbox
round trip, and tiny ONNX models built here (onnx.helper) run end to end through onnxruntime."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from iiw.pipelines import registry
from iiw.pipelines.detect.onnx_model import ModelError, use_model_folders
from iiw.pipelines.detect.yolo import decode, letterbox_image, nms
from iiw.pipelines.errors import ParameterError

onnx = pytest.importorskip("onnx")
from onnx import TensorProto, helper, numpy_helper  # noqa: E402


@pytest.fixture(autouse=True)
def _models_in_tmp_path(tmp_path):
    """The models these tests build are named from tmp_path, as a user's IIW_MODELS_DIR would hold them."""
    use_model_folders(tmp_path)
    yield
    use_model_folders()


NAMES = ["crack", "dent", "scratch"]


class _Model:
    path = Path("hand-made.onnx")


# One object: a 40 x 20 box centred at (100, 140) in input pixels, class 1 (dent) at 0.8; a second candidate at
# (200, 60), 10 x 10, class 2 at 0.3; the rest zero.
def _yolov8_tensor(num_candidates: int = 6) -> np.ndarray:
    out = np.zeros((1, 4 + len(NAMES), num_candidates), dtype=np.float32)
    out[0, :4, 0] = (100, 140, 40, 20)
    out[0, 4 + 1, 0] = 0.8
    out[0, :4, 1] = (200, 60, 10, 10)
    out[0, 4 + 2, 1] = 0.3
    return out


def _yolov5_tensor() -> np.ndarray:
    rows = np.zeros((1, 6, 5 + len(NAMES)), dtype=np.float32)
    rows[0, 0, :5] = (100, 140, 40, 20, 0.5)
    rows[0, 0, 5 + 1] = 0.8  # score 0.5 * 0.8 = 0.4
    rows[0, 1, :5] = (200, 60, 10, 10, 1.0)
    rows[0, 1, 5 + 2] = 0.3
    return rows


def _nms_tensor() -> np.ndarray:
    out = np.zeros((1, 5, 6), dtype=np.float32)
    out[0, 0] = (80, 130, 120, 150, 0.8, 1)
    out[0, 1] = (195, 55, 205, 65, 0.3, 2)
    return out


def test_yolov8_layout_decodes_to_corner_boxes_and_best_class():
    boxes, scores, classes, coefficients = decode([_yolov8_tensor()], num_classes=3, layout="auto", model=_Model())
    assert boxes.shape == (6, 4) and coefficients is None
    np.testing.assert_allclose(boxes[0], (80, 130, 120, 150))
    np.testing.assert_allclose(boxes[1], (195, 55, 205, 65))
    assert (classes[0], classes[1]) == (1, 2)
    np.testing.assert_allclose(scores[:2], (0.8, 0.3))


def test_yolov8_rows_layout_is_the_transpose():
    rows = _yolov8_tensor().transpose(0, 2, 1).copy()
    boxes, scores, classes, _ = decode([rows], num_classes=3, layout="auto", model=_Model())
    np.testing.assert_allclose(boxes[0], (80, 130, 120, 150))
    assert classes[0] == 1 and scores[0] == pytest.approx(0.8)


def test_yolov5_layout_multiplies_objectness_by_class_score():
    boxes, scores, classes, _ = decode([_yolov5_tensor()], num_classes=3, layout="auto", model=_Model())
    np.testing.assert_allclose(boxes[0], (80, 130, 120, 150))
    assert classes[0] == 1 and scores[0] == pytest.approx(0.4)
    assert classes[1] == 2 and scores[1] == pytest.approx(0.3)


def test_nms_layouts_pass_boxes_through():
    boxes, scores, classes, _ = decode([_nms_tensor()], num_classes=3, layout="auto", model=_Model())
    np.testing.assert_allclose(boxes[0], (80, 130, 120, 150))
    assert classes.tolist()[:2] == [1, 2] and scores[0] == pytest.approx(0.8)
    four = [np.array([[2]]), _nms_tensor()[:, :, :4], _nms_tensor()[:, :, 4], _nms_tensor()[:, :, 5].astype(np.int32)]
    boxes, scores, classes, _ = decode(four, num_classes=3, layout="auto", model=_Model())
    assert len(boxes) == 2  # the count output cuts off the padding rows
    np.testing.assert_allclose(boxes[1], (195, 55, 205, 65))
    assert classes.tolist() == [1, 2]


def test_a_shape_that_fits_no_layout_names_the_shape_and_the_class_count():
    with pytest.raises(ModelError, match=r"\(1, 9, 50\).*3 classes"):
        decode([np.zeros((1, 9, 50), np.float32)], num_classes=3, layout="auto", model=_Model())
    with pytest.raises(ModelError, match="not an NMS layout"):
        decode([_yolov8_tensor(8)], num_classes=3, layout="nms", model=_Model())


def test_nms_keeps_the_best_of_overlapping_boxes_per_class():
    boxes = np.array(
        [
            [0, 0, 10, 10],  # 0: best
            [1, 1, 11, 11],  # 1: IoU with 0 = 81 / 119 = 0.68 -> dropped at 0.5
            [20, 20, 30, 30],  # 2: apart -> kept
            [0, 0, 10, 10],  # 3: same place as 0 but another class -> kept
            [5, 0, 15, 10],  # 4: IoU with 0 = 50 / 150 = 0.33 -> kept at 0.5
        ],
        dtype=np.float32,
    )
    scores = np.array([0.9, 0.8, 0.7, 0.6, 0.5], dtype=np.float32)
    classes = np.array([0, 0, 0, 1, 0])
    assert nms(boxes, scores, classes, iou_threshold=0.5).tolist() == [0, 2, 3, 4]
    # At 0.3 box 4 (IoU 0.33) goes too.
    assert nms(boxes, scores, classes, iou_threshold=0.3).tolist() == [0, 2, 3]
    assert nms(boxes[:0], scores[:0], classes[:0], iou_threshold=0.5).tolist() == []


def test_letterbox_round_trip_of_coordinates_and_pixels():
    image = np.zeros((200, 300, 3), dtype=np.uint8)
    image[50:60, 100:120] = 255  # a bright patch, x 100..120, y 50..60
    batch, box = letterbox_image(image, (640, 640))
    assert batch.shape == (1, 3, 640, 640) and batch.dtype == np.float32
    # 300 -> 640 wide (scale 2.1333), 200 -> 427 high, padded by (640 - 427) / 2 = 106.5 -> 106 rows on top.
    assert box.scale_x == pytest.approx(640 / 300) and box.scale_y == pytest.approx(427 / 200)
    assert (box.pad_x, box.pad_y) == (0.0, 106.0)
    points = np.array([[100.0, 50.0], [120.0, 60.0], [0.0, 0.0], [300.0, 200.0]])
    np.testing.assert_allclose(box.to_image_xy(box.to_input(points)), points, atol=1e-9)
    x0, y0 = box.to_input(points[0])
    x1, y1 = box.to_input(points[1])
    patch = batch[0, 0, int(y0) + 2 : int(y1) - 2, int(x0) + 2 : int(x1) - 2]
    assert patch.min() > 0.99  # the patch lands where the map says
    assert batch[0, 0, :100].max() == pytest.approx(114 / 255)  # padding grey above the image
    assert box.to_image(np.array([x0, y0, x1, y1]), (200, 300)) == (100, 50, 120, 60)


# --- tiny ONNX models through onnxruntime -------------------------------------------------------------------------


def _constant_model(
    path: Path, outputs: list[np.ndarray], metadata: dict[str, str] | None, input_hw: tuple = ("height", "width")
) -> Path:
    """An ONNX model whose outputs are the given tensors (plus 0 * the input's mean, so the input is used)."""
    image = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, *input_hw])
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["mean"], keepdims=0),
        helper.make_node("Mul", ["mean", "zero"], ["nothing"]),
    ]
    initialisers = [numpy_helper.from_array(np.array(0.0, np.float32), "zero")]
    infos = []
    for i, tensor in enumerate(outputs):
        name = f"output{i}"
        constant = f"constant{i}"
        initialisers.append(numpy_helper.from_array(tensor.astype(np.float32), constant))
        nodes.append(helper.make_node("Add", [constant, "nothing"], [name]))
        infos.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, list(tensor.shape)))
    graph = helper.make_graph(nodes, "constant", [image], infos, initialisers)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    for key, value in (metadata or {}).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


METADATA = {"imgsz": "[320, 320]", "names": str(dict(enumerate(NAMES)))}


@pytest.mark.parametrize(
    "layout, tensors",
    [
        ("yolov8", [_yolov8_tensor()]),
        ("yolov5", [_yolov5_tensor()]),
        ("nms", [_nms_tensor()]),
        ("nms4", [np.array([[2.0]]), _nms_tensor()[:, :, :4], _nms_tensor()[:, :, 4], _nms_tensor()[:, :, 5]]),
    ],
)
def test_each_layout_end_to_end_through_onnxruntime(tmp_path, layout, tensors):
    model = _constant_model(tmp_path / f"{layout}.onnx", tensors, METADATA)
    # A 320 x 240 image letterboxed to 320: scale 1, 40 rows of padding on top, so input (80, 130, 120, 150)
    # is image (80, 90, 120, 110).
    image = np.zeros((240, 320, 3), dtype=np.uint8)
    output = registry.get("detector", "yolo").run(image, {"model": model.name, "confidence_threshold": 0.2})
    detections = output.detections
    assert output.rivets == ()
    assert [d.kind for d in detections] == ["dent", "scratch"]
    assert detections[0].bbox == (80, 90, 120, 110)
    assert detections[1].bbox == (195, 15, 205, 25)
    assert detections[0].mask.shape == (20, 40) and detections[0].mask.all()
    expected_score = 0.4 if layout == "yolov5" else 0.8
    assert detections[0].confidence == pytest.approx(expected_score)
    higher = registry.get("detector", "yolo").run(image, {"model": model.name, "confidence_threshold": 0.5}).detections
    assert [d.kind for d in higher] == ([] if layout == "yolov5" else ["dent"])


def test_sidecar_json_gives_names_and_size_to_an_export_without_metadata(tmp_path):
    model = _constant_model(tmp_path / "bare.onnx", [_yolov8_tensor()], None)
    image = np.zeros((240, 320, 3), dtype=np.uint8)
    with pytest.raises(ModelError, match="names no classes"):
        registry.get("detector", "yolo").run(image, {"model": model.name})
    (tmp_path / "bare.json").write_text('{"names": ["crack", "dent", "scratch"], "imgsz": 320}')
    detections = registry.get("detector", "yolo").run(image, {"model": model.name}).detections
    assert detections[0].kind == "dent" and detections[0].bbox == (80, 90, 120, 110)


def test_segmentation_export_gives_the_models_mask_inside_the_box(tmp_path):
    rows = np.zeros((1, 4 + 3 + 1, 4), dtype=np.float32)
    rows[0, :4, 0] = (100, 140, 40, 20)
    rows[0, 4 + 1, 0] = 0.8
    rows[0, 7, 0] = 10.0  # coefficient of the one prototype
    prototypes = np.full((1, 1, 80, 80), -1.0, dtype=np.float32)  # a quarter of the input's resolution
    prototypes[0, 0, 128 // 4 : 152 // 4, 80 // 4 : 100 // 4] = 1.0  # the left half of the box, all its rows
    model = _constant_model(tmp_path / "seg.onnx", [rows, prototypes], METADATA)
    (detection,) = (
        registry.get("detector", "yolo").run(np.zeros((240, 320, 3), np.uint8), {"model": model.name}).detections
    )
    assert detection.bbox == (80, 90, 120, 110)
    # The mask covers the left half of the box (columns 80..100), within a pixel of resampling.
    covered = detection.mask.mean(axis=0)
    assert covered[:18].min() > 0.9 and covered[22:].max() < 0.1


def test_bad_models_get_one_clear_error(tmp_path):
    image = np.zeros((64, 64, 3), dtype=np.uint8)
    yolo = registry.get("detector", "yolo")
    with pytest.raises(ParameterError, match="no model named 'missing.onnx'; known models: .*skin_defects_se.onnx"):
        yolo.run(image, {"model": "missing.onnx"})
    garbage = tmp_path / "garbage.onnx"
    garbage.write_bytes(b"this is not a model")
    with pytest.raises(ModelError, match="not a loadable ONNX model"):
        yolo.run(image, {"model": garbage.name})
    fixed = _constant_model(tmp_path / "fixed.onnx", [_yolov8_tensor()], METADATA, input_hw=(320, 320))
    with pytest.raises(ModelError, match="fixed 320x320 input, not 640x640"):
        yolo.run(image, {"model": fixed.name, "input_size_px": 640})
    wrong = _constant_model(tmp_path / "wrong.onnx", [np.zeros((1, 12, 30), np.float32)], METADATA)
    with pytest.raises(ModelError, match=r"output shape \(1, 12, 30\) does not fit 3 classes"):
        yolo.run(image, {"model": wrong.name})


def test_iiw_detect_runs_a_users_export_with_model_and_masks(tmp_path, capsys):
    import json

    import cv2

    from iiw.server.cli import main

    model = _constant_model(tmp_path / "user.onnx", [_yolov8_tensor()], METADATA)
    image_path = tmp_path / "still.png"
    cv2.imwrite(str(image_path), np.zeros((240, 320, 3), dtype=np.uint8))
    code = main(
        [
            "detect",
            str(image_path),
            "--detector",
            "yolo",
            "--model",
            str(model),
            "--params",
            '{"confidence_threshold": 0.5}',
            "--masks",
            str(tmp_path / "masks"),
        ]
    )
    assert code == 0
    (result,) = json.loads(capsys.readouterr().out)["results"]
    assert result["detections"] == [{"kind": "dent", "confidence": 0.8, "bbox": [80, 90, 120, 110]}]
    mask = cv2.imread(str(tmp_path / "masks" / "still.png"), cv2.IMREAD_GRAYSCALE)
    assert (mask > 0).sum() == 40 * 20 and mask[90:110, 80:120].all()
    assert main(["detect", str(image_path), "--detector", "yolo", "--model", str(tmp_path / "none.onnx")]) == 2
    assert "none.onnx: no such file" in capsys.readouterr().err
