"""Sample flights for fitting and checking the calibration model (pipelines.evidence.calibration).

Each flight is a randomised sample flight (pipelines.sample.Variation: lighting, paint, seams, scratches, panel
edges, depth bias and dropout, pose error, all drawn from the seed), its trajectory and standoff chosen by the seed
too. It is rendered, run through the default detector and located once, and cached (one pickle per flight under
the cache folder, named by the detector's parameters too, so that a refit takes seconds and a changed detector is
run afresh). How many frames saw a finding is evidence, so a fit must see short flights as well as long ones (or a
crack seen in all 24 frames of a short flight reads as weakly as a false finding of a long one): every_nth gives
the flight that took every n-th of those frames, the same path flown with fewer frames. Each flight is then fused,
each finding's evidence assessed, and the finding labelled real when its position lies within MATCH_DISTANCE_M of
a true crack's line (cracks are the defects; scratches, paint chips, seams and edges are what a false finding
fires on).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iiw.pipelines import registry
from iiw.pipelines.evidence import FrameView, frame_view
from iiw.pipelines.evidence.assess import finding_features
from iiw.pipelines.frames import CameraModel
from iiw.pipelines.fusion.lines import median_distance_to_line
from iiw.pipelines.fusion.multiview import fuse_cracks
from iiw.pipelines.geometry.backproject import Observation, locate_crack
from iiw.pipelines.geometry.params import LocalizationParams
from iiw.pipelines.sample import Variation, generate_flight
from iiw.pipelines.sample.options import RenderOptions

DETECTOR = "baseline"
# A finding this close to a true defect's line (metres) is on it: the localization benchmark's duplicate distance.
MATCH_DISTANCE_M = 0.02
_TRAJECTORIES = ("line", "zigzag")
_STANDOFFS_M = (0.5, 1.0, 1.5, 2.0, 0.75)
# The shipped model is fitted and checked on whole flights (step 1). Steps 1 2 add each flight as every second
# frame of it, a shorter flight: with whole 40-frame flights alone, a crack seen in all 24 frames of a 24-frame
# flight reads weaker than one seen in 40 of 40 (found on development seeds at 1.5 m).
FRAME_STEPS = (1,)


@dataclass(frozen=True)
class LocatedFlight:
    """One flight after detection and location: its camera, every frame's FrameView, the located observations
    with the frame index of each, and the ground-truth defects (world metres)."""

    name: str
    camera: CameraModel
    views: list[FrameView]
    observations: list[Observation]
    frames: list[int]
    defects: list[dict]

    def cached(self) -> dict:
        """The flight as plain values and arrays (what the cache keeps: it outlives changes to the classes)."""
        return {
            "name": self.name,
            "camera": self.camera,
            "indices": [v.index for v in self.views],
            "poses": [v.camera_to_world for v in self.views],
            "depths": [v.depth for v in self.views],
            "depth_steps": [v.depth_step for v in self.views],
            "observations": [vars(o) for o in self.observations],
            "frames": self.frames,
            "defects": self.defects,
        }

    @classmethod
    def of_cache(cls, record: dict) -> LocatedFlight:
        camera = record["camera"]
        views = [
            FrameView(index=index, camera=camera, camera_to_world=pose, depth=depth, depth_step=step)
            for index, pose, depth, step in zip(
                record["indices"], record["poses"], record["depths"], record["depth_steps"], strict=True
            )
        ]
        return cls(
            name=record["name"],
            camera=camera,
            views=views,
            observations=[Observation(**o) for o in record["observations"]],
            frames=record["frames"],
            defects=record["defects"],
        )


def flight_options(seed: int) -> tuple[str, RenderOptions]:
    """The trajectory and render options of the flight of `seed`."""
    return _TRAJECTORIES[seed % 2], RenderOptions(standoff_m=_STANDOFFS_M[seed % len(_STANDOFFS_M)])


def located_flight(seed: int, *, frames: int, cache_dir: Path) -> LocatedFlight:
    """The flight of `seed`, from the cache when it holds it."""
    trajectory, options = flight_options(seed)
    detector = registry.get("detector", DETECTOR)
    params = detector.validate({})
    version = hashlib.sha256(json.dumps(params.model_dump(), sort_keys=True).encode()).hexdigest()[:10]
    suffix = options.name_suffix() or "default"
    path = cache_dir / f"{DETECTOR}-{version}-random-{trajectory}-{seed}-{frames}-{suffix}.pickle"
    if path.is_file():
        return LocatedFlight.of_cache(pickle.loads(path.read_bytes()))
    flight = generate_flight(
        trajectory=trajectory, seed=seed, frames=frames, options=options, variation=Variation.draw(seed)
    )
    localization = LocalizationParams(depth_noise_per_m2=options.depth_noise_per_m2)
    views, observations, frame_of = [], [], []
    for frame in flight.frames():
        views.append(frame_view(frame, camera=flight.camera))
        for detection in detector.run(frame.colour, params).detections:
            observation = locate_crack(
                detection,
                depth=frame.depth,
                camera=flight.camera,
                body_to_world=frame.body_to_world,
                params=localization,
                image=frame.colour,
            )
            if observation is not None:
                observations.append(observation)
                frame_of.append(frame.index)
    located = LocatedFlight(
        name=flight.name,
        camera=flight.camera,
        views=views,
        observations=observations,
        frames=frame_of,
        defects=list(flight.ground_truth["defects"]),
    )
    cache_dir.mkdir(parents=True, exist_ok=True)
    path.write_bytes(pickle.dumps(located.cached()))
    return located


def every_nth(flight: LocatedFlight, step: int) -> LocatedFlight:
    """The flight as if only every `step`-th of its frames (the first, then every step-th after it) had been
    taken: their views and observations. step 1 gives the flight itself."""
    if step < 1:
        raise ValueError(f"step must be at least 1, not {step}")
    kept = {view.index for view in flight.views[::step]}
    members = [k for k, frame in enumerate(flight.frames) if frame in kept]
    return LocatedFlight(
        name=flight.name if step == 1 else f"{flight.name}-every-{step}",
        camera=flight.camera,
        views=[view for view in flight.views if view.index in kept],
        observations=[flight.observations[k] for k in members],
        frames=[flight.frames[k] for k in members],
        defects=flight.defects,
    )


@dataclass(frozen=True)
class LabelledFindings:
    """features: (N, F) evidence features (FEATURE_NAMES); real: (N,) bool; detector_confidence: (N,) the
    maximum of each finding's detections' scores."""

    features: np.ndarray
    real: np.ndarray
    detector_confidence: np.ndarray


def labelled_findings(flight: LocatedFlight) -> LabelledFindings:
    """Fuse the flight's observations, compute each finding's evidence features and label it against the truth."""
    params = LocalizationParams()
    findings = fuse_cracks(
        flight.observations,
        gate_m=params.gate_m,
        shape_gate_m=params.shape_gate_m,
        depth_gate_m=params.depth_gate_m,
        frames=flight.frames,
    )
    assessed = finding_features(
        findings,
        observations=flight.observations,
        frames=flight.frames,
        views=flight.views,
        params=params,
    )
    real = [
        any(
            median_distance_to_line(np.asarray(f.position)[None], np.asarray(d["polyline"])) <= MATCH_DISTANCE_M
            for d in flight.defects
            if d["kind"] == "crack"
        )
        for f in findings
    ]
    return LabelledFindings(
        features=np.array([features for _, features in assessed]).reshape(len(findings), -1),
        real=np.array(real, dtype=bool),
        detector_confidence=np.array([max(flight.observations[m].confidence for m in f.members) for f in findings]),
    )


def pooled(sets: list[LabelledFindings]) -> LabelledFindings:
    """The findings of several flights as one set."""
    return LabelledFindings(
        features=np.concatenate([s.features for s in sets]),
        real=np.concatenate([s.real for s in sets]),
        detector_confidence=np.concatenate([s.detector_confidence for s in sets]),
    )


def add_flight_set_arguments(parser: argparse.ArgumentParser, *, seeds: list[int]) -> None:
    """The flights a calibration is fitted or checked on: `--seeds`, `--frames`, `--steps`, `--cache`."""
    parser.add_argument("--seeds", type=int, nargs="+", default=seeds)
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument(
        "--steps",
        type=int,
        nargs="+",
        default=list(FRAME_STEPS),
        help="each flight also as if every n-th frame alone had been taken (1: all; 2: 20 of 40)",
    )
    parser.add_argument("--cache", type=Path, default=Path("/tmp/iiw-calibration-flights"))
