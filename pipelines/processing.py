"""The per-frame processing step: enhance, detect, locate. Pure: no database, no files.

Ingest, re-processing runs, live sessions and the parallel executor all call `process_frame` on each frame and
then store and fuse what it returns, so a frame is processed the same way wherever it comes from.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from pydantic import BaseModel

from iiw.pipelines import registry
from iiw.pipelines.detect.types import Detection, Rivet
from iiw.pipelines.enhance.chain import FilterChain
from iiw.pipelines.errors import ParameterError
from iiw.pipelines.evidence.visibility import FrameView, frame_view
from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.geometry.backproject import Observation, locate_crack, locate_detection
from iiw.pipelines.geometry.params import LocalizationParams, Locator
from iiw.pipelines.geometry.stereo import StereoParams, stereo_depth


@dataclass(frozen=True)
class RivetSighting:
    """One rivet in one frame: centre (x, y) and radius in pixels; observation: its world position (kind
    'rivet'), None where the frame has no depth under it."""

    x: float
    y: float
    radius_px: float
    observation: Observation | None


@dataclass(frozen=True)
class FrameResult:
    """What processing found in one frame.

    index: the frame's index in its recording. detections: the detector's output on the enhanced image.
    observations: for each detection, in the same order, its located Observation, or None when the frame has
    no depth under it (or no depth at all). stereo_depth: (H, W) float32 metres computed from the frame's stereo
    pair when it had no depth of its own, else None. view: the frame's pose and coarse depth, which the evidence
    of the flight's findings is computed from after fusion (pipelines.evidence).
    """

    index: int
    detections: tuple[Detection, ...]
    observations: tuple[Observation | None, ...]
    stereo_depth: np.ndarray | None = None
    # The rivets the detector found in the enhanced image (empty for detectors that do not look for rivets).
    rivets: tuple[RivetSighting, ...] = ()
    view: FrameView | None = None


def process_frame(
    frame: Frame,
    *,
    camera: CameraModel,
    chain: FilterChain,
    detector: registry.Entry,
    detector_params: BaseModel,
    locator: Locator = "crack_line",
    localization: LocalizationParams | None = None,
    stereo: StereoParams | None = None,
) -> FrameResult:
    """Apply `chain` to the frame's colour image (with its right image, if it has one), run `detector` on the
    enhanced left image and locate each detection from the frame's depth and pose.

    detector_params: validated by `detector.validate`. A chain whose output is not an image of the frame's own
    shape (a stereo display mode) raises ParameterError, since detections must stay in the frame's pixels.
    locator: 'crack_line' (pipelines.geometry.backproject.locate_crack, with `localization`; crack ends are found in
    the frame's own colour image, not the enhanced one, so that a display filter never changes a length) or
    'box_centre' (the box centre, as published). A frame without depth but with a right image and a stereo camera
    gets its depth from the pair (pipelines.geometry.stereo, with `stereo`).
    """
    enhanced, _right = chain.apply(frame.colour, right=frame.right)
    if enhanced.shape != frame.colour.shape:
        raise ParameterError(
            f"the filter chain turns a {frame.colour.shape} frame into {enhanced.shape}: a chain that is processed "
            "must keep the frame's size (stereo display modes are for viewing only)"
        )
    found = detector.run(enhanced, detector_params)
    detections = found.detections
    depth, from_stereo = frame.depth, None
    if depth is None and frame.right is not None and camera.right is not None:
        depth = from_stereo = stereo_depth(frame.colour, right=frame.right, camera=camera, params=stereo)
    if locator == "box_centre":

        def locate(d):
            return locate_detection(d, depth=depth, camera=camera, body_to_world=frame.body_to_world)
    else:

        def locate(d):
            return locate_crack(
                d,
                depth=depth,
                camera=camera,
                body_to_world=frame.body_to_world,
                params=localization,
                image=frame.colour,
            )

    observations = tuple(None if depth is None else locate(d) for d in detections)
    rivets = tuple(
        RivetSighting(
            r.x, r.y, r.radius, None if depth is None else _locate_rivet(r, depth=depth, camera=camera, frame=frame)
        )
        for r in found.rivets
    )
    return FrameResult(
        index=frame.index,
        detections=detections,
        observations=observations,
        stereo_depth=from_stereo,
        rivets=rivets,
        view=frame_view(frame, camera=camera, depth=depth),
    )


def _locate_rivet(rivet: Rivet, *, depth: np.ndarray, camera: CameraModel, frame: Frame) -> Observation | None:
    """The rivet's head (a disc of its radius) back-projected from the (H, W) float32 depth in metres, as ACIS
    locates a detection."""
    height, width = frame.colour.shape[:2]
    u, v = int(round(rivet.x)), int(round(rivet.y))
    reach = int(np.ceil(rivet.radius)) + 1
    x0, y0 = max(0, u - reach), max(0, v - reach)
    x1, y1 = min(width, u + reach + 1), min(height, v + reach + 1)
    disc = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
    cv2.circle(disc, (u - x0, v - y0), max(1, int(rivet.radius)), 1, -1)
    head = Detection("rivet", 1.0, (x0, y0, x1, y1), disc.astype(bool))
    return locate_detection(head, depth=depth, camera=camera, body_to_world=frame.body_to_world)
