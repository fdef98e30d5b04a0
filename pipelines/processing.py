"""The per-frame processing step: enhance, detect, locate. Pure: no database, no files.

Ingest, re-processing runs, live sessions and the parallel executor all call `process_frame` on each frame and
then store and fuse what it returns, so a frame is processed the same way wherever it comes from.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import BaseModel

from iiw.pipelines import registry
from iiw.pipelines.detect.iiw.sightings import RivetSighting, rivet_sightings
from iiw.pipelines.detect.types import Detection
from iiw.pipelines.enhance.chain import FilterChain
from iiw.pipelines.errors import ParameterError
from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.geometry.backproject import Observation, locate_crack, locate_detection
from iiw.pipelines.geometry.params import LocalizationParams
from iiw.pipelines.geometry.stereo import StereoParams, stereo_depth

Locator = Literal["iiw", "acis"]


@dataclass(frozen=True)
class FrameResult:
    """What processing found in one frame.

    index: the frame's index in its recording. detections: the detector's output on the enhanced image.
    observations: for each detection, in the same order, its located Observation, or None when the frame has
    no depth under it (or no depth at all). stereo_depth: (H, W) float32 metres computed from the frame's stereo
    pair when it had no depth of its own, else None.
    """

    index: int
    detections: tuple[Detection, ...]
    observations: tuple[Observation | None, ...]
    stereo_depth: np.ndarray | None = None
    # The rivets the IIW detector's rivet finder saw in the enhanced image (empty for other detectors).
    rivets: tuple[RivetSighting, ...] = ()


def process_frame(
    frame: Frame,
    *,
    camera: CameraModel,
    chain: FilterChain,
    detector: registry.Entry,
    detector_params: BaseModel,
    locator: Locator = "iiw",
    localization: LocalizationParams | None = None,
    stereo: StereoParams | None = None,
) -> FrameResult:
    """Apply `chain` to the frame's colour image (with its right image, if it has one), run `detector` on the
    enhanced left image and locate each detection from the frame's depth and pose.

    detector_params: validated by `detector.validate`. A chain whose output is not an image of the frame's own
    shape (a stereo display mode) raises ParameterError, since detections must stay in the frame's pixels.
    locator: 'iiw' (pipelines.geometry.backproject.locate_crack, with `localization`; crack ends are found in
    the frame's own colour image, not the enhanced one, so that a display filter never changes a length) or
    'acis' (the box centre, as published). A frame without depth but with a right image and a stereo camera
    gets its depth from the pair (pipelines.geometry.stereo, with `stereo`).
    """
    enhanced, _right = chain.apply(frame.colour, right=frame.right)
    if enhanced.shape != frame.colour.shape:
        raise ParameterError(
            f"the filter chain turns a {frame.colour.shape} frame into {enhanced.shape}: a chain that is processed "
            "must keep the frame's size (stereo display modes are for viewing only)"
        )
    detections = tuple(detector.run(enhanced, detector_params))
    depth, from_stereo = frame.depth, None
    if depth is None and frame.right is not None and camera.right is not None:
        depth = from_stereo = stereo_depth(frame.colour, right=frame.right, camera=camera, params=stereo)
    if locator == "acis":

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
    rivets = (
        ()
        if detector.name != "iiw"
        else rivet_sightings(
            enhanced, params=detector_params, depth=depth, camera=camera, body_to_world=frame.body_to_world
        )
    )
    return FrameResult(
        index=frame.index, detections=detections, observations=observations, stereo_depth=from_stereo, rivets=rivets
    )
