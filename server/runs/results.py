"""Storing what a run found: one detection row per detection, then the fused findings, inside the caller's
transaction."""

from __future__ import annotations

from sqlalchemy.orm import Session

from iiw.pipelines.detect.types import Detection as Detected
from iiw.pipelines.geometry.backproject import Observation
from iiw.pipelines.geometry.fusion import Cluster, FusedCrack, fuse_cracks, fuse_observations
from iiw.pipelines.processing import FrameResult
from iiw.server.frames.storage import encode_mask_png
from iiw.server.models import Detection, Finding, ProcessingRun
from iiw.server.rivets.service import store_rivets
from iiw.server.runs.pipeline import Pipeline


def store_results(
    session: Session, *, run: ProcessingRun, pipeline: Pipeline, results: list[tuple[int, FrameResult]]
) -> None:
    """Add `results` ((frame row id, FrameResult) pairs, frames in order) to `run` as detections and findings."""
    params = pipeline.detector_params.model_dump()
    located: list[tuple[Detection, Observation, int]] = []
    for frame_id, result in results:
        for detected, observation in zip(result.detections, result.observations, strict=True):
            row = _detection_row(detected, observation, detector=pipeline.detector.name, params=params)
            row.frame_id = frame_id
            run.detections.append(row)
            if observation is not None:
                located.append((row, observation, result.index))
    session.flush()
    add_findings(session, run=run, pipeline=pipeline, located=located)
    store_rivets(session, run=run, results=results)


def detection_rows(result: FrameResult, *, pipeline: Pipeline) -> list[Detection]:
    """One unsaved detection row per detection of `result`, in order (live sessions store frame by frame)."""
    params = pipeline.detector_params.model_dump()
    return [
        _detection_row(d, o, detector=pipeline.detector.name, params=params)
        for d, o in zip(result.detections, result.observations, strict=True)
    ]


def add_findings(
    session: Session, *, run: ProcessingRun, pipeline: Pipeline, located: list[tuple[Detection, Observation, int]]
) -> None:
    """Fuse `located` ((detection row, its observation, frame index), frames in order) into `run`'s findings."""
    frames = [index for _, _, index in located] if pipeline.keep_same_frame_apart else None
    observations = [obs for _, obs, _ in located]
    if pipeline.locator == "iiw":
        params = pipeline.localization
        clusters = fuse_cracks(
            observations,
            gate_m=params.gate_m,
            shape_gate_m=params.shape_gate_m,
            depth_gate_m=params.depth_gate_m,
            frames=frames,
        )
    else:
        clusters = fuse_observations(observations, gate_m=pipeline.gate_m, frames=frames)
    for cluster in clusters:
        session.add(
            Finding(
                flight=run.flight,
                run=run,
                status="new",
                detections=[located[i][0] for i in cluster.members],
                **finding_columns(cluster),
            )
        )
    session.flush()


def finding_columns(cluster: Cluster | FusedCrack) -> dict:
    """The Finding columns that fusion decides: kind, position, length, confidence, count, IIW's geometry."""
    x, y, z = (float(v) for v in cluster.position)
    return {
        "kind": cluster.kind,
        "x": x,
        "y": y,
        "z": z,
        "length_mm": None if cluster.length_m is None else float(cluster.length_m) * 1000.0,
        "confidence": float(cluster.confidence),
        "observation_count": len(cluster.members),
        **_geometry(cluster),
    }


def _geometry(cluster) -> dict:
    """The finding columns of IIW's fusion (covariance, widths, crack line); nothing for ACIS clusters."""
    if not isinstance(cluster, FusedCrack):
        return {}

    def mm(metres):
        return None if metres is None else float(metres) * 1000.0

    return {
        "covariance": [[float(v) for v in row] for row in cluster.covariance],
        "width_max_mm": mm(cluster.width_max_m),
        "width_mean_mm": mm(cluster.width_mean_m),
        "polyline": None if cluster.polyline is None else [[round(float(v), 5) for v in p] for p in cluster.polyline],
    }


def _detection_row(detection: Detected, observation: Observation | None, *, detector: str, params: dict) -> Detection:
    x0, y0, x1, y1 = (int(v) for v in detection.bbox)
    row = Detection(
        detector=detector,
        params=params,
        kind=detection.kind,
        confidence=float(detection.confidence),
        x0=x0,
        y0=y0,
        x1=x1,
        y1=y1,
        mask_png=encode_mask_png(detection.mask),
        truncated=False,
    )
    if observation is not None:
        row.x, row.y, row.z = (float(v) for v in observation.position)
        row.depth_m = float(observation.depth_m)
        row.length_mm = float(observation.length_m) * 1000.0
        row.truncated = bool(observation.truncated)
    return row
