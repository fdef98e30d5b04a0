"""Rivets seen in a frame, located in the world the way detections are (ACIS back-projection from depth)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from iiw.pipelines.detect.iiw.detector import IIWParams, find_image_rivets
from iiw.pipelines.detect.types import Detection
from iiw.pipelines.frames import CameraModel
from iiw.pipelines.geometry.backproject import Observation, locate_detection


@dataclass(frozen=True)
class RivetSighting:
    """One rivet in one frame: centre (x, y) and radius in pixels; observation: its world position (kind
    'rivet'), None where the frame has no depth under it."""

    x: float
    y: float
    radius_px: float
    observation: Observation | None


def rivet_sightings(
    image: np.ndarray,
    *,
    params: IIWParams,
    depth: np.ndarray | None,
    camera: CameraModel,
    body_to_world: np.ndarray,
) -> tuple[RivetSighting, ...]:
    """The rivets of an (H, W[, 3]) image, each located from the (H, W) float32 depth in metres (if any)."""
    height, width = image.shape[:2]
    sightings = []
    for rivet in find_image_rivets(image, params):
        observation = None
        if depth is not None:
            reach = int(np.ceil(rivet.radius)) + 1
            x0, y0 = max(0, int(round(rivet.x)) - reach), max(0, int(round(rivet.y)) - reach)
            x1, y1 = min(width, int(round(rivet.x)) + reach + 1), min(height, int(round(rivet.y)) + reach + 1)
            disc = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
            cv2.circle(disc, (int(round(rivet.x)) - x0, int(round(rivet.y)) - y0), max(1, int(rivet.radius)), 1, -1)
            head = Detection("rivet", 1.0, (x0, y0, x1, y1), disc.astype(bool))
            observation = locate_detection(head, depth=depth, camera=camera, body_to_world=body_to_world)
        sightings.append(RivetSighting(rivet.x, rivet.y, rivet.radius, observation))
    return tuple(sightings)
