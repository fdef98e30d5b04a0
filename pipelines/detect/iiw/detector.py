"""The IIW surface crack detector (paper section V.C.1), registered as detector 'iiw'.

Rivets by circular arcs -> regions of interest around them (or the whole image) -> Mallat-Zhong multiscale
edges -> coarse-to-fine linking and propagation depth -> a feature vector per scale-1 edge -> the neural
classifier -> crack edges, filled across to the crack's dark pixels and grouped into detections. Given a light
sweep (a stack of images of one spot), the edges are found on the sweep's median image and lines that glint in
some image of the sweep are scratches, not cracks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.ndimage import find_objects

from iiw.pipelines.detect.iiw import sweep
from iiw.pipelines.detect.iiw.classifier import load_net
from iiw.pipelines.detect.iiw.features import EdgeSet, edge_features, surface_brightness
from iiw.pipelines.detect.iiw.propagation import propagation_depth
from iiw.pipelines.detect.iiw.rivets import Rivet, find_rivets, regions_of_interest
from iiw.pipelines.detect.iiw.wavelets import WaveletScale, scale_edges, wavelet_transform
from iiw.pipelines.detect.types import Detection, DetectorOutput
from iiw.pipelines.errors import PipelineError
from iiw.pipelines.images import require_image, to_grey
from iiw.pipelines.params import slider
from iiw.pipelines.registry import register

# h0 and g0 have even length, so every scale from 2 on samples the image half a pixel right of and below each
# pixel's centre; rivet centres, found at scale 2, are moved back by this much.
_SCALE_2_SHIFT_PX = 0.5
# Crack edges within this many pixels of each other are one crack.
_MERGE_GAP_PX = 3


class IIWParams(BaseModel):
    """Parameters of the IIW crack detector."""

    model_config = ConfigDict(extra="forbid")

    scope: Literal["rivets", "image"] = Field(
        "rivets",
        description="Search the regions around rivets (the paper's method, for riveted skins) or the "
        "whole image (concrete, roads, unriveted skin)",
    )
    min_edge_length_px: float = slider(
        10.0, ge=2.0, le=200.0, step=1.0, unit="px", help="Edges with fewer pixels are dropped (rivet arcs and cracks)"
    )
    max_arc_fit_error_px: float = slider(
        0.6,
        ge=0.05,
        le=5.0,
        step=0.05,
        unit="px",
        help="An edge is a rivet arc when its RMS distance from its fitted circle is at most this",
    )
    min_rivet_radius_px: float = slider(1.0, ge=0.5, le=100.0, step=0.5, unit="px", help="Smallest rivet head radius")
    max_rivet_radius_px: float = slider(15.0, ge=1.0, le=300.0, step=0.5, unit="px", help="Largest rivet head radius")
    roi_offset_px: float = slider(
        80.0, ge=5.0, le=1000.0, step=5.0, unit="px", help="Each region of interest spans +- this around a rivet centre"
    )
    max_link_angle_deg: float = slider(
        60.0,
        ge=1.0,
        le=90.0,
        step=1.0,
        unit="deg",
        help="Neighbouring edge points join one edge when their gradient angles differ by less than this",
    )
    threshold_percentile: float = slider(
        90.0,
        ge=50.0,
        le=99.9,
        step=0.5,
        unit="%",
        help="Edge points are the wavelet modulus maxima above this percentile of each scale's magnitude histogram",
    )
    hysteresis_fraction: float = slider(
        0.5,
        ge=0.1,
        le=1.0,
        step=0.05,
        help="Weaker modulus maxima down to this fraction of the threshold extend "
        "an edge that reaches the threshold (1: no hysteresis, as in the paper)",
    )
    classifier: Literal["paper", "extended"] = Field(
        "extended", description="The paper's 6-4-1 net on its six features, or the extended net on fourteen"
    )
    # 0.6, not 0.5: on the train halves of the real crack sets (training/tune_iiw_detector.py) it gains UAV75's
    # thin cracks beside planking joints 0.03-0.04 F1 and costs the other sets at most 0.015.
    classifier_threshold: float = slider(
        0.6, ge=0.0, le=1.0, step=0.01, help="Edges the classifier rates at least this likely to be cracks are cracks"
    )
    max_crack_width_px: float = slider(
        7.0,
        ge=1.0,
        le=40.0,
        step=1.0,
        unit="px",
        help="Dark pixels between a crack's two edges up to this far apart are filled in as crack",
    )
    glint_ratio: float = slider(
        1.2,
        ge=1.0,
        le=5.0,
        step=0.05,
        help="With a light sweep: a line whose pixels shine this many times their "
        "median brightness in the brightest image glints, so it is a scratch",
    )


@dataclass(frozen=True)
class Analysis:
    """Everything the detector computed on one image or sweep (the training script reads it too).

    grey: (H, W) float32 the analysed image (a sweep's median). stack: (N, H, W) float32 the sweep (N = 1 for
    one image). rivets: found rivets. region: (H, W) bool searched pixels. edges: scale-1 edges (after the
    length filter). features: (count, F) rows for edge labels 1..count. probability: (count,) crack probability.
    """

    grey: np.ndarray
    stack: np.ndarray
    rivets: list[Rivet]
    region: np.ndarray
    edges: EdgeSet
    features: np.ndarray
    probability: np.ndarray


def grey_stack(image: np.ndarray) -> np.ndarray:
    """(N, H, W) float32 grey 0..255 from one image ((H, W) or (H, W, 3)) or a sweep ((N, H, W) or (N, H, W, 3)).

    A 3-D array whose last axis has 3 entries is one RGB image. uint8 or uint16.
    """
    require_image(image, owner="detector 'iiw'", sweep=True)
    single = image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)
    return np.ascontiguousarray(to_grey(image[None] if single else image))


def rivets_in(scales: list[WaveletScale], params: IIWParams) -> list[Rivet]:
    """Rivets found on scale 2 of a wavelet transform, centres in image pixels."""
    found = find_rivets(
        scales[1],
        min_edge_length_px=params.min_edge_length_px,
        max_arc_fit_error_px=params.max_arc_fit_error_px,
        min_radius_px=params.min_rivet_radius_px,
        max_radius_px=params.max_rivet_radius_px,
        percentile=params.threshold_percentile,
        max_link_angle_deg=params.max_link_angle_deg,
    )
    return [Rivet(r.x - _SCALE_2_SHIFT_PX, r.y - _SCALE_2_SHIFT_PX, r.radius, r.arcs, r.pixels) for r in found]


def find_image_rivets(image: np.ndarray, params: IIWParams | None = None) -> list[Rivet]:
    """Rivets in one image or sweep ((H, W[, 3]) or (N, H, W[, 3]) uint8/uint16), centres (x, y) in pixels."""
    params = params or IIWParams()
    stack = grey_stack(image)
    if stack.shape[1] == 0 or stack.shape[2] == 0:
        return []
    return rivets_in(wavelet_transform(np.median(stack, axis=0) if len(stack) > 1 else stack[0]), params)


def analyse(image: np.ndarray, params: IIWParams, *, classify: bool = True) -> Analysis:
    """Rivets, regions, multiscale edges, propagation, features and crack probability of one image or sweep.

    classify: False leaves the probabilities at 0 (the training script, before there are weights).
    """
    stack = grey_stack(image)
    grey = np.median(stack, axis=0).astype(np.float32) if len(stack) > 1 else stack[0]
    scales = wavelet_transform(grey)
    rivets = rivets_in(scales, params)
    if params.scope == "rivets":
        region = regions_of_interest(rivets, grey.shape, offset_px=params.roi_offset_px)
    else:
        region = np.ones(grey.shape, dtype=bool)
    labels, counts, thresholds = [], [], []
    for scale in scales:
        scale_labels, count, threshold = scale_edges(
            scale,
            percentile=params.threshold_percentile,
            max_angle_deg=params.max_link_angle_deg,
            region=region,
            low_fraction=params.hysteresis_fraction,
        )
        labels.append(scale_labels)
        counts.append(count)
        thresholds.append(threshold)
    # Only scale-1 edges are classified; short ones are dropped there (coarse edges of any length can link).
    sizes = np.bincount(labels[0].ravel(), minlength=counts[0] + 1)
    long_enough = sizes >= params.min_edge_length_px
    long_enough[0] = False
    renumber = np.zeros(counts[0] + 1, dtype=np.int32)
    renumber[long_enough] = np.arange(1, int(long_enough.sum()) + 1)
    edges = EdgeSet(renumber[labels[0]], int(long_enough.sum()))
    propagation = propagation_depth(
        [edges.labels, labels[1], labels[2]],
        [edges.count, counts[1], counts[2]],
        [s.angle for s in scales],
        max_angle_deg=params.max_link_angle_deg,
    )
    extended = params.classifier == "extended"
    features = edge_features(edges, scales, thresholds, propagation, labels[1:], grey=grey, extended=extended)
    probability = np.zeros(edges.count)
    if classify and edges.count:
        net = load_net(params.classifier)
        if len(net.features) != features.shape[1]:
            raise PipelineError(
                f"the shipped '{params.classifier}' IIW classifier takes {len(net.features)} "
                f"features, not {features.shape[1]}: retrain it (training/train_iiw_classifier.py)"
            )
        probability = net.probability(features)
    return Analysis(grey, stack, rivets, region, edges, features, probability)


def crack_lines(analysis: Analysis, params: IIWParams, chosen: np.ndarray) -> tuple[np.ndarray, int]:
    """The chosen edges (bool per label 1..count) filled across to the crack's dark pixels and grouped into lines.

    Returns ((H, W) int32 line labels, 1..count on crack pixels, and the count).
    """
    keep = np.concatenate([[False], chosen])
    crack_edges = keep[analysis.edges.labels]
    if not crack_edges.any():
        return np.zeros(crack_edges.shape, dtype=np.int32), 0
    width = int(params.max_crack_width_px)
    closing = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (width + 1, width + 1))
    closed = cv2.morphologyEx(crack_edges.astype(np.uint8), cv2.MORPH_CLOSE, closing).astype(bool)
    darker = analysis.grey < surface_brightness(analysis.grey) - 2.0
    pixels = crack_edges | (closed & darker)
    gap = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * _MERGE_GAP_PX + 1, 2 * _MERGE_GAP_PX + 1))
    grown = cv2.dilate(pixels.astype(np.uint8), gap)
    count, groups = cv2.connectedComponents(grown, connectivity=8)
    return np.where(pixels, groups, 0).astype(np.int32), count - 1


@register("detector", "iiw", IIWParams)
def detect_iiw(image: np.ndarray, *, params: IIWParams) -> DetectorOutput:
    """Cracks near rivets (or anywhere) by multiscale wavelet edges and a neural classifier; sweeps tell scratches.

    image: one image, (H, W) or (H, W, 3) uint8/uint16, or a light sweep of one spot, (N, H, W) or (N, H, W, 3);
    not modified. Returns kind 'crack' detections (bbox x0, y0, x1, y1 exclusive; mask on the crack's pixels;
    confidence the classifier's highest probability among the crack's edges), sorted by confidence, highest
    first, and the rivets found on the way (centres in image pixels), whatever the scope.
    """
    stack = grey_stack(image)
    if stack.shape[1] < 2 or stack.shape[2] < 2:
        return DetectorOutput(())
    analysis = analyse(image, params)
    rivets = tuple(analysis.rivets)
    chosen = analysis.probability >= params.classifier_threshold
    lines, count = crack_lines(analysis, params, chosen)
    if count == 0:
        return DetectorOutput((), rivets)
    glints = sweep.scratches(analysis.stack, lines, count, glint_ratio=params.glint_ratio)
    edge_ids = analysis.edges.labels
    confidence = np.zeros(count + 1)
    on_crack_edge = (edge_ids > 0) & (lines > 0)
    np.maximum.at(confidence, lines[on_crack_edge], analysis.probability[edge_ids[on_crack_edge] - 1])
    detections = []
    for line, (rows, columns) in enumerate(find_objects(lines), start=1):
        if glints[line - 1]:
            continue
        x0, y0, x1, y1 = columns.start, rows.start, columns.stop, rows.stop
        detections.append(Detection("crack", float(confidence[line]), (x0, y0, x1, y1), lines[y0:y1, x0:x1] == line))
    return DetectorOutput(tuple(sorted(detections, key=lambda d: d.confidence, reverse=True)), rivets)
