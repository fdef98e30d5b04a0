"""Sample flights for fitting and checking the calibration model (pipelines.evidence.calibration).

Each flight is a randomised sample flight (pipelines.sample.Variation: lighting, paint, seams, scratches, panel
edges, depth bias and dropout, pose error, all drawn from the seed), its trajectory and standoff chosen by the seed
too, flown in each of FLIGHT_SHAPES (a short flight, a longer one, a dense 30 Hz one over the same path). It is
rendered and run through the default pipeline as `iiw ingest` runs it (frame policy, filters, detector, locator)
once, and cached (one pickle per flight under the cache folder, named by a digest of the pipeline's provenance
too, so that a refit takes seconds and a changed pipeline is run afresh). Each flight is then fused,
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
from typing import Any

import numpy as np

from iiw.pipelines.evidence import FrameView
from iiw.pipelines.evidence.assess import finding_features
from iiw.pipelines.flight import PipelineChoice
from iiw.pipelines.frames import CameraModel
from iiw.pipelines.fusion.lines import median_distance_to_line
from iiw.pipelines.fusion.multiview import fuse_cracks
from iiw.pipelines.geometry.backproject import Observation
from iiw.pipelines.geometry.params import LocalizationParams
from iiw.pipelines.sample import Variation, generate_flight
from iiw.pipelines.sample.options import RenderOptions

# A finding this close to a true defect's line (metres) is on it: the localization benchmark's duplicate distance.
MATCH_DISTANCE_M = 0.02
_TRAJECTORIES = ("line", "zigzag")
STANDOFFS_M = (0.5, 1.0, 1.5, 2.0, 0.75)


@dataclass(frozen=True)
class FlightShape:
    """How many frames a flight takes over its path, at what frame rate (Hz)."""

    frames: int
    frame_rate_hz: float


# How many frames saw a finding is evidence, so the fit sees short flights, long ones and dense 30 Hz ones over
# the same paths: fitted on 40-frame flights alone, real cracks seen in all 24 frames of a short flight at 1.5 m
# read weaker than false findings on rivets seen in most frames of a dense 96-frame one (development seeds).
FLIGHT_SHAPES = {
    "20": FlightShape(frames=20, frame_rate_hz=10.0),
    "40": FlightShape(frames=40, frame_rate_hz=10.0),
    "80@30Hz": FlightShape(frames=80, frame_rate_hz=30.0),
}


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


def flight_options(seed: int, shape: FlightShape) -> tuple[str, RenderOptions]:
    """The trajectory and render options of the flight of `seed` flown as `shape`."""
    options = RenderOptions(standoff_m=STANDOFFS_M[seed % len(STANDOFFS_M)], frame_rate_hz=shape.frame_rate_hz)
    return _TRAJECTORIES[seed % 2], options


def located_flight(seed: int, *, shape: FlightShape, cache_dir: Path) -> LocatedFlight:
    """The flight of `seed` flown as `shape` and run through the default pipeline the way `iiw ingest` runs it
    (its frame policy, filters, detector and locator), from the cache when it holds it."""
    trajectory, options = flight_options(seed, shape)
    pipeline = PipelineChoice().resolve()
    version = hashlib.sha256(json.dumps(_settings(pipeline.provenance()), sort_keys=True).encode()).hexdigest()[:10]
    suffix = options.name_suffix() or "default"
    path = cache_dir / f"{version}-random-{trajectory}-{seed}-{shape.frames}-{suffix}.pickle"
    if path.is_file():
        return LocatedFlight.of_cache(pickle.loads(path.read_bytes()))
    flight = generate_flight(
        trajectory=trajectory, seed=seed, frames=shape.frames, options=options, variation=Variation.draw(seed)
    )
    # Fused later, from the cache (labelled_findings), so that a refit needs no frame processed again.
    results = pipeline.picked_results(flight.frames(), camera=flight.camera)
    located = [(o, r.index) for r in results for o in r.observations if o is not None]
    flown = LocatedFlight(
        name=flight.name,
        camera=flight.camera,
        views=[r.view for r in results if r.view is not None],
        observations=[o for o, _ in located],
        frames=[index for _, index in located],
        defects=list(flight.ground_truth["defects"]),
    )
    cache_dir.mkdir(parents=True, exist_ok=True)
    path.write_bytes(pickle.dumps(flown.cached()))
    return flown


def _settings(provenance: Any) -> Any:
    """The pipeline's provenance without its schemas and reporting threshold: what decides the cached observations
    (the threshold is chosen from these flights, and a schema carries it as its default)."""
    if isinstance(provenance, dict):
        return {k: _settings(v) for k, v in provenance.items() if k not in ("schema", "report_threshold")}
    if isinstance(provenance, list):
        return [_settings(v) for v in provenance]
    return provenance


def flights_of(seeds: list[int], *, shapes: list[str], cache_dir: Path) -> list[LocatedFlight]:
    """Each seed flown as each of the named FLIGHT_SHAPES, seed by seed."""
    return [located_flight(seed, shape=FLIGHT_SHAPES[name], cache_dir=cache_dir) for seed in seeds for name in shapes]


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
    """The flights a calibration is fitted or checked on: `--seeds`, `--shapes`, `--cache`."""
    parser.add_argument("--seeds", type=int, nargs="+", default=seeds)
    parser.add_argument(
        "--shapes",
        nargs="+",
        choices=list(FLIGHT_SHAPES),
        default=list(FLIGHT_SHAPES),
        help="how each seed is flown: frames, and the frame rate when not 10 Hz (default: all)",
    )
    parser.add_argument("--cache", type=Path, default=Path("/tmp/iiw-calibration-flights"))
