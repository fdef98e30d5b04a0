"""Scoring boxes against labelled boxes: per-class precision, recall and AP at an IoU threshold (AP50 at 0.5).

A detection is a true positive when its IoU with a not yet matched labelled box of its class reaches the
threshold (greedy, best score first, per image, as in PASCAL VOC and COCO). AP is the area under the
precision-recall curve with precision made monotone (all-point interpolation, VOC 2010 onwards).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a), len(b)) IoU of x0 y0 x1 y1 boxes."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.clip(rb - lt, 0, None).prod(axis=2)
    area_a = np.clip(a[:, 2:] - a[:, :2], 0, None).prod(axis=1)
    area_b = np.clip(b[:, 2:] - b[:, :2], 0, None).prod(axis=1)
    return inter / np.maximum(area_a[:, None] + area_b[None, :] - inter, 1e-12)


@dataclass
class ClassScore:
    """What one class scored: AP at the IoU threshold, and precision/recall of the detections at or above
    the operating confidence."""

    labelled: int
    ap: float
    precision: float
    recall: float


@dataclass
class BoxScorer:
    """Accumulates images, then scores per class. iou: match threshold; operating_confidence: where P and R are read."""

    num_classes: int
    iou: float = 0.5
    operating_confidence: float = 0.25
    _scores: list[list[np.ndarray]] = field(init=False)  # per class: the score array of each image
    _hits: list[list[np.ndarray]] = field(init=False)
    _labelled: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self._scores = [[] for _ in range(self.num_classes)]
        self._hits = [[] for _ in range(self.num_classes)]
        self._labelled = np.zeros(self.num_classes, dtype=np.int64)

    def add(
        self,
        boxes: np.ndarray,
        scores: np.ndarray,
        classes: np.ndarray,
        true_boxes: np.ndarray,
        true_classes: np.ndarray,
    ) -> None:
        """One image: detections (K, 4) x0 y0 x1 y1 with scores and class indices; labelled boxes and classes."""
        boxes, scores, classes = np.asarray(boxes).reshape(-1, 4), np.asarray(scores), np.asarray(classes)
        true_boxes, true_classes = np.asarray(true_boxes).reshape(-1, 4), np.asarray(true_classes)
        for c in range(self.num_classes):
            mine = classes == c
            truth = true_boxes[true_classes == c]
            self._labelled[c] += len(truth)
            order = np.argsort(-scores[mine], kind="stable")
            candidates, candidate_scores = boxes[mine][order], scores[mine][order]
            hits = np.zeros(len(candidates), dtype=bool)
            if len(truth) and len(candidates):
                iou = box_iou(candidates, truth)
                taken = np.zeros(len(truth), dtype=bool)
                for i in range(len(candidates)):
                    free = np.where(taken, -1.0, iou[i])
                    best = int(free.argmax())
                    if free[best] >= self.iou:
                        taken[best] = True
                        hits[i] = True
            self._scores[c].append(candidate_scores)
            self._hits[c].append(hits)

    def score(self) -> list[ClassScore]:
        out = []
        for c in range(self.num_classes):
            scores = np.concatenate(self._scores[c]) if self._scores[c] else np.zeros(0)
            hits = np.concatenate(self._hits[c]) if self._hits[c] else np.zeros(0, dtype=bool)
            labelled = int(self._labelled[c])
            order = np.argsort(-scores, kind="stable")
            hits = hits[order]
            true_positives = np.cumsum(hits)
            precision = true_positives / np.arange(1, len(hits) + 1) if len(hits) else np.zeros(0)
            recall = true_positives / labelled if labelled else np.zeros(len(hits))
            operating = scores[order] >= self.operating_confidence
            count = int(operating.sum())
            out.append(
                ClassScore(
                    labelled=labelled,
                    ap=average_precision(recall, precision) if labelled else 0.0,
                    precision=float(true_positives[count - 1] / count) if count else 0.0,
                    recall=float(true_positives[count - 1] / labelled) if count and labelled else 0.0,
                )
            )
        return out


def average_precision(recall: np.ndarray, precision: np.ndarray) -> float:
    """Area under the precision-recall curve (recall rising), precision made non-increasing from the right."""
    r = np.concatenate([[0.0], recall, [recall[-1] if len(recall) else 0.0]])
    p = np.concatenate([[1.0], precision, [0.0]])
    p = np.maximum.accumulate(p[::-1])[::-1]
    steps = np.flatnonzero(r[1:] != r[:-1])
    return float(np.sum((r[steps + 1] - r[steps]) * p[steps + 1]))
