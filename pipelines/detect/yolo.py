"""Any YOLO-style ONNX export run through onnxruntime on the CPU: letterbox, run, decode, non-maximum suppression.

By default it runs IIW's shipped aircraft-skin defect model (pipelines/models/skin_defects_se.onnx, trained by
training/train_detector.py); `model` names a user's own export instead. Output layouts read:

- YOLOv5-style (1, N, 5 + C): cx, cy, w, h, objectness, C class scores per row; score = objectness * class.
- YOLOv8/11-style (1, 4 + C, N) (or its transpose (1, N, 4 + C)): cx, cy, w, h, C class scores per column.
- NMS built in: one (1, K, 6) output x0, y0, x1, y1, score, class, or four outputs (count (1, 1), boxes
  (1, K, 4) x0 y0 x1 y1, scores (1, K), classes (1, K)) as TensorRT-style end-to-end exports give.
- YOLOv8/11 segmentation: (1, 4 + C + M, N) with mask prototypes (1, M, h, w) as the second output; each
  detection's mask is then the model's mask inside its box, else the whole box.

Coordinates are in the letterboxed input's pixels and mapped back to the image. The input is RGB in 0..1.
"""

from __future__ import annotations

import math
from typing import Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from iiw.pipelines.detect.onnx_model import (
    LoadedModel,
    ModelError,
    ModelName,
    class_names,
    input_size,
    load_model,
    resolve_model_path,
    rgb_uint8,
)
from iiw.pipelines.detect.types import Detection, DetectorOutput
from iiw.pipelines.params import slider
from iiw.pipelines.registry import register

SHIPPED_MODEL = "skin_defects_se.onnx"
# Ultralytics' letterbox grey, so that exports trained with it see the padding they were trained on.
PAD_VALUE = 114
Layout = Literal["auto", "yolov5", "yolov8", "nms"]


class YoloParams(BaseModel):
    """Parameters of the onnxruntime YOLO detector."""

    model_config = ConfigDict(extra="forbid")

    model: ModelName = Field(
        "",
        description="Name of an ONNX YOLO export in the models folder or IIW_MODELS_DIR; empty for IIW's shipped "
        "aircraft-skin defect model",
    )
    confidence_threshold: float = slider(
        0.25, ge=0.01, le=1.0, step=0.01, help="Detections scoring below this are dropped"
    )
    iou_threshold: float = slider(
        0.45,
        ge=0.05,
        le=0.95,
        step=0.05,
        help="Non-maximum suppression: a box overlapping a better one of its class by more than this IoU is dropped",
    )
    input_size_px: int = slider(
        0,
        ge=0,
        le=1536,
        step=32,
        unit="px",
        help="Square input the image is letterboxed to; 0 takes the model's own (fixed input or metadata imgsz)",
    )
    threads: int = slider(2, ge=1, le=16, step=1, help="CPU threads onnxruntime may use")
    max_detections: int = slider(100, ge=1, le=1000, step=1, help="At most this many detections per image")
    layout: Layout = Field("auto", description="Output layout; auto tells them apart by shape and class count")


@register("detector", "yolo", YoloParams)
def detect_yolo(image: np.ndarray, *, params: YoloParams) -> DetectorOutput:
    """Defects found by a YOLO-style ONNX model (by default the shipped aircraft-skin defect detector).

    image: (H, W, 3) uint8/uint16 RGB or (H, W) grey; not modified.
    Returns detections of the model's class names: bbox (x0, y0, x1, y1) pixels, x1 and y1 exclusive; mask the
    model's mask inside the box for segmentation models, else the whole box; confidence the class score.
    Sorted by confidence, highest first. No rivets.
    """
    rgb = rgb_uint8(image, "yolo")
    height, width = rgb.shape[:2]
    if height == 0 or width == 0:
        return DetectorOutput(())
    loaded = load_model(resolve_model_path(params.model, SHIPPED_MODEL), threads=params.threads)
    names = class_names(loaded)
    if names is None:
        raise ModelError(loaded.path, "names no classes: add metadata 'names' or a sidecar JSON with \"names\"")
    target = input_size(loaded, params.input_size_px)
    batch, letterbox = letterbox_image(rgb, target)
    outputs = loaded.run(batch)
    boxes, scores, classes, coefficients = decode(outputs, num_classes=len(names), layout=params.layout, model=loaded)
    keep = scores >= params.confidence_threshold
    boxes, scores, classes = boxes[keep], scores[keep], classes[keep]
    coefficients = coefficients[keep] if coefficients is not None else None
    chosen = nms(boxes, scores, classes, iou_threshold=params.iou_threshold)[: params.max_detections]
    masks = None
    if coefficients is not None:
        masks = _instance_masks(outputs[1][0], coefficients[chosen], target)
    detections = []
    for rank, index in enumerate(chosen):
        x0, y0, x1, y1 = letterbox.to_image(boxes[index], (height, width))
        if x1 <= x0 or y1 <= y0:
            continue
        if masks is None:
            mask = np.ones((y1 - y0, x1 - x0), dtype=bool)
        else:
            mask = letterbox.mask_to_image(masks[rank], (height, width))[y0:y1, x0:x1]
        kind = names[int(classes[index])] if 0 <= classes[index] < len(names) else f"class {int(classes[index])}"
        detections.append(Detection(kind=kind, confidence=float(scores[index]), bbox=(x0, y0, x1, y1), mask=mask))
    return DetectorOutput(tuple(sorted(detections, key=lambda d: d.confidence, reverse=True)))


class Letterbox:
    """The map from image pixels to the letterboxed input: input x = image x * scale_x + pad_x (and so for y)."""

    def __init__(self, scale_x: float, scale_y: float, pad_x: float, pad_y: float, content_hw: tuple[int, int]):
        self.scale_x, self.scale_y, self.pad_x, self.pad_y = scale_x, scale_y, pad_x, pad_y
        self.content_hw = content_hw

    def to_input(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) input pixels of (..., 2) image pixel coordinates x, y."""
        return np.asarray(xy, dtype=np.float64) * (self.scale_x, self.scale_y) + (self.pad_x, self.pad_y)

    def to_image_xy(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) image pixels of (..., 2) input pixel coordinates x, y (the inverse of to_input)."""
        return (np.asarray(xy, dtype=np.float64) - (self.pad_x, self.pad_y)) / (self.scale_x, self.scale_y)

    def to_image(self, box: np.ndarray, image_hw: tuple[int, int]) -> tuple[int, int, int, int]:
        """Integer (x0, y0, x1, y1) image pixels, x1/y1 exclusive and clipped, of an input-pixel x0 y0 x1 y1 box."""
        height, width = image_hw
        (x0, y0), (x1, y1) = self.to_image_xy(np.reshape(box, (2, 2)))
        return (
            int(np.clip(math.floor(x0), 0, width)),
            int(np.clip(math.floor(y0), 0, height)),
            int(np.clip(math.ceil(x1), 0, width)),
            int(np.clip(math.ceil(y1), 0, height)),
        )

    def mask_to_image(self, mask: np.ndarray, image_hw: tuple[int, int]) -> np.ndarray:
        """(H, W) bool image mask from an input-sized float mask (the padding cut off, then resized)."""
        top, left = int(round(self.pad_y)), int(round(self.pad_x))
        content = mask[top : top + self.content_hw[0], left : left + self.content_hw[1]]
        resized = cv2.resize(content.astype(np.float32), (image_hw[1], image_hw[0]), interpolation=cv2.INTER_LINEAR)
        return resized > 0.5


def letterbox_image(rgb: np.ndarray, target_hw: tuple[int, int]) -> tuple[np.ndarray, Letterbox]:
    """(1, 3, h, w) float32 0..1 batch of `rgb` scaled to fit target_hw, aspect kept, centred on grey padding."""
    height, width = rgb.shape[:2]
    target_h, target_w = target_hw
    scale = min(target_h / height, target_w / width)
    new_h, new_w = max(1, round(height * scale)), max(1, round(width * scale))
    pad_y, pad_x = (target_h - new_h) / 2, (target_w - new_w) / 2
    top, left = int(pad_y), int(pad_x)
    canvas = np.full((target_h, target_w, 3), PAD_VALUE, dtype=np.uint8)
    interpolation = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
    canvas[top : top + new_h, left : left + new_w] = cv2.resize(rgb, (new_w, new_h), interpolation=interpolation)
    batch = canvas.transpose(2, 0, 1)[None].astype(np.float32) / 255.0
    # The map uses the per-axis scale the content was actually resized by (sizes are rounded to pixels).
    return batch, Letterbox(new_w / width, new_h / height, float(left), float(top), (new_h, new_w))


def decode(
    outputs: list[np.ndarray], *, num_classes: int, layout: Layout, model: LoadedModel
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Candidates from raw outputs: boxes (K, 4) x0 y0 x1 y1 input px, scores (K,), classes (K,) int,
    mask coefficients (K, M) for segmentation exports, else None."""
    chosen = _layout(outputs, num_classes, layout, model)
    if chosen == "nms4":
        count = int(np.asarray(outputs[0]).reshape(-1)[0])
        boxes = np.asarray(outputs[1], dtype=np.float32).reshape(-1, 4)[:count]
        scores = np.asarray(outputs[2], dtype=np.float32).reshape(-1)[:count]
        classes = np.asarray(outputs[3]).reshape(-1)[:count].astype(np.int64)
        return boxes, scores, classes, None
    out = np.asarray(outputs[0], dtype=np.float32)[0]
    if chosen == "nms":
        return out[:, :4], out[:, 4], out[:, 5].astype(np.int64), None
    if chosen == "yolov5":
        scores_all = out[:, 5 : 5 + num_classes] * out[:, 4:5]
        return _best_class(_xywh_to_xyxy(out[:, :4]), scores_all, None)
    rows = out if chosen == "yolov8-rows" else out.T  # (N, 4 + C [+ M])
    coefficients = rows[:, 4 + num_classes :] if chosen == "yolov8-seg" else None
    return _best_class(_xywh_to_xyxy(rows[:, :4]), rows[:, 4 : 4 + num_classes], coefficients)


def _layout(outputs: list[np.ndarray], num_classes: int, layout: Layout, model: LoadedModel) -> str:
    """Which layout the outputs have: 'yolov5', 'yolov8' (4 + C rows), 'yolov8-rows' (4 + C columns),
    'yolov8-seg', 'nms' or 'nms4'; a ModelError says what was found where nothing fits."""
    shapes = [tuple(np.shape(o)) for o in outputs]
    c = num_classes
    if len(outputs) == 4 and layout in ("auto", "nms"):
        if len(shapes[1]) == 3 and shapes[1][2] == 4 and len(shapes[2]) == 2 and len(shapes[3]) == 2:
            return "nms4"
    first = shapes[0]
    if len(first) != 3 or first[0] != 1:
        raise ModelError(model.path, f"output shape {first} is not a YOLO layout (expected (1, rows, columns))")
    rows, columns = first[1], first[2]
    if len(outputs) == 2 and len(shapes[1]) == 4 and layout in ("auto", "yolov8"):
        masks = shapes[1][1]
        if rows == 4 + c + masks:
            return "yolov8-seg"
    if layout == "nms" or (layout == "auto" and columns == 6 and columns != 5 + c and rows != 4 + c):
        if columns != 6:
            raise ModelError(model.path, f"output shape {first} is not an NMS layout (1, K, 6)")
        return "nms"
    if layout in ("auto", "yolov5") and columns == 5 + c:
        return "yolov5"
    if layout in ("auto", "yolov8") and rows == 4 + c:
        return "yolov8"
    if layout in ("auto", "yolov8") and columns == 4 + c:
        return "yolov8-rows"
    expected = {
        "auto": f"(1, N, {5 + c}) YOLOv5, (1, {4 + c}, N) YOLOv8/11 or (1, K, 6) with NMS",
        "yolov5": f"(1, N, {5 + c})",
        "yolov8": f"(1, {4 + c}, N)",
        "nms": "(1, K, 6)",
    }[layout]
    raise ModelError(model.path, f"output shape {first} does not fit {c} classes; expected {expected}")


def _xywh_to_xyxy(xywh: np.ndarray) -> np.ndarray:
    half = xywh[:, 2:4] / 2
    return np.concatenate([xywh[:, :2] - half, xywh[:, :2] + half], axis=1)


def _best_class(boxes: np.ndarray, class_scores: np.ndarray, coefficients: np.ndarray | None):
    classes = class_scores.argmax(axis=1)
    scores = class_scores[np.arange(len(classes)), classes]
    return boxes, scores.astype(np.float32), classes.astype(np.int64), coefficients


def nms(boxes: np.ndarray, scores: np.ndarray, classes: np.ndarray, *, iou_threshold: float) -> np.ndarray:
    """Indices kept by greedy per-class non-maximum suppression, best score first.

    boxes: (K, 4) x0 y0 x1 y1; scores: (K,); classes: (K,). A box is dropped when its IoU with a kept box of
    the same class exceeds iou_threshold.
    """
    order = np.argsort(-scores, kind="stable")
    boxes = np.asarray(boxes, dtype=np.float64)
    areas = np.clip(boxes[:, 2] - boxes[:, 0], 0, None) * np.clip(boxes[:, 3] - boxes[:, 1], 0, None)
    kept: list[int] = []
    suppressed = np.zeros(len(boxes), dtype=bool)
    for position, index in enumerate(order):
        if suppressed[index]:
            continue
        kept.append(int(index))
        rest = order[position + 1 :]
        rest = rest[~suppressed[rest] & (classes[rest] == classes[index])]
        if rest.size == 0:
            continue
        inter_w = np.clip(
            np.minimum(boxes[index, 2], boxes[rest, 2]) - np.maximum(boxes[index, 0], boxes[rest, 0]), 0, None
        )
        inter_h = np.clip(
            np.minimum(boxes[index, 3], boxes[rest, 3]) - np.maximum(boxes[index, 1], boxes[rest, 1]), 0, None
        )
        inter = inter_w * inter_h
        iou = inter / np.maximum(areas[index] + areas[rest] - inter, 1e-12)
        suppressed[rest[iou > iou_threshold]] = True
    return np.array(kept, dtype=np.int64)


def _instance_masks(prototypes: np.ndarray, coefficients: np.ndarray, target_hw: tuple[int, int]) -> np.ndarray:
    """(K, H, W) float masks at the input size from (M, h, w) prototypes and (K, M) coefficients (sigmoid)."""
    m, h, w = prototypes.shape
    logits = (coefficients @ prototypes.reshape(m, -1)).reshape(-1, h, w)
    masks = 1.0 / (1.0 + np.exp(-logits))
    return (
        np.stack([cv2.resize(mask, (target_hw[1], target_hw[0]), interpolation=cv2.INTER_LINEAR) for mask in masks])
        if len(masks)
        else np.zeros((0, *target_hw), dtype=np.float32)
    )
