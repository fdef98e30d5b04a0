"""Storing what a flight pipeline found: one detection row per detection, the fused findings and rivets, inside
the caller's transaction. Nothing here decides anything: fusion is the pipeline's (pipelines.flight)."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy.orm import Session

from iiw.pipelines.detect.types import Detection as Detected
from iiw.pipelines.evidence import Assessment
from iiw.pipelines.flight import FlightFindings, FlightPipeline
from iiw.pipelines.fusion.acis import Cluster
from iiw.pipelines.fusion.multiview import FusedCrack
from iiw.pipelines.geometry.backproject import Observation
from iiw.pipelines.processing import FrameResult
from iiw.server.frames.storage import encode_mask_png
from iiw.server.models import UNREVIEWED, Detection, Finding, ProcessingRun
from iiw.server.rivets.service import store_rivets


def store_results(
    session: Session,
    *,
    run: ProcessingRun,
    pipeline: FlightPipeline,
    frame_ids: Sequence[int],
    results: Sequence[FrameResult],
    fused: FlightFindings,
) -> None:
    """Add `results` (one per frame, in order; frame_ids: the frame row of each) and their fusion `fused`
    (pipeline.fuse(results)) to `run` as detections, findings and rivets."""
    rows = []
    for frame_id, result in zip(frame_ids, results, strict=True):
        rows.append(detection_rows(result, pipeline=pipeline))
        for row in rows[-1]:
            row.frame_id = frame_id
            run.detections.append(row)
    session.flush()
    for finding in fused.findings:
        session.add(
            Finding(
                flight=run.flight,
                run=run,
                status=UNREVIEWED,
                detections=[rows[frame][number] for frame, number in fused.detections_of(finding)],
                **finding_columns(finding, fused.assessment_of(finding)),
            )
        )
    session.flush()
    store_rivets(session, run=run, rivets=fused.rivets, frame_ids=frame_ids, results=results)


def detection_rows(result: FrameResult, *, pipeline: FlightPipeline) -> list[Detection]:
    """One unsaved detection row per detection of `result`, in order."""
    params = pipeline.detector_params.model_dump()
    return [
        _detection_row(d, o, detector=pipeline.detector.name, params=params)
        for d, o in zip(result.detections, result.observations, strict=True)
    ]


def finding_columns(finding: Cluster | FusedCrack, assessment: Assessment | None = None) -> dict:
    """The Finding columns that fusion decides: kind, position, length, confidence, count, multi-view geometry,
    evidence. confidence: the assessment's calibrated one; without an assessment (a live finding before its
    flight settles) its detections' maximum, and no evidence."""
    x, y, z = (float(v) for v in finding.position)
    return {
        "kind": finding.kind,
        "x": x,
        "y": y,
        "z": z,
        "length_mm": None if finding.length_m is None else float(finding.length_m) * 1000.0,
        "confidence": float(finding.confidence if assessment is None else assessment.confidence),
        "detector_confidence": float(finding.confidence),
        "evidence": None if assessment is None else assessment.evidence.record(),
        "observation_count": len(finding.members),
        **_geometry(finding),
    }


def _geometry(finding: Cluster | FusedCrack) -> dict:
    """The finding columns of multi-view fusion (covariance, length uncertainty, widths, crack line); nothing for
    ACIS clusters."""
    if not isinstance(finding, FusedCrack):
        return {}

    def mm(metres):
        return None if metres is None else float(metres) * 1000.0

    return {
        "covariance": [[float(v) for v in row] for row in finding.covariance],
        "length_sigma_mm": mm(finding.length_sigma_m),
        "width_max_mm": mm(finding.width_max_m),
        "width_mean_mm": mm(finding.width_mean_m),
        "polyline": None if finding.polyline is None else [[round(float(v), 5) for v in p] for p in finding.polyline],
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
