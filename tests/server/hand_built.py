"""Hand-built flights for tests whose right answer is known: the rows a flight needs, written directly, and crack
observations stored through the same code an ingest uses (server.runs.results.store_results)."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime

import numpy as np
from sqlalchemy.orm import Session

from iiw.pipelines.detect.types import Detection
from iiw.pipelines.flight import PipelineChoice
from iiw.pipelines.geometry.backproject import Observation
from iiw.pipelines.processing import FrameResult
from iiw.server.models import Finding, Flight, Frame, ProcessingRun, Structure
from iiw.server.runs.results import store_results


def add_flight(
    session: Session, *, name: str, structure: Structure, created_at: datetime, frames: int = 0
) -> tuple[Flight, ProcessingRun]:
    """A complete flight of `structure` with its complete run 1 (reported) and `frames` frames (identity poses)."""
    flight = Flight(
        name=name,
        structure=structure,
        source_path=f"/hand-built/{name}",
        source_format="native",
        status="complete",
        frame_count=frames,
        artefact_dir=f"flights/{name}",
        pipeline={},
        fusion_gate_m=0.15,
        created_at=created_at,
    )
    run = ProcessingRun(number=1, status="complete", pipeline={}, flight=flight, frame_count=frames)
    for index in range(frames):
        flight.frames.append(
            Frame(index=index, timestamp=0.1 * index, body_to_world=np.eye(4).tolist(), colour_path=f"{index}.png")
        )
    session.add_all([flight, run])
    session.flush()
    return flight, run


def crack_seen(x: float, *, length_m: float) -> Observation:
    """One view of a crack along world x centred at (x, 0, 1), seen from 1 m straight above, `length_m` long."""
    position = np.array([x, 0.0, 1.0])
    return Observation(
        position=position,
        camera_position=np.array([x, 0.0, 0.0]),
        depth_m=1.0,
        kind="crack",
        confidence=0.9,
        length_m=length_m,
        truncated=False,
        covariance=np.eye(3) * 1e-6,
        polyline=np.array([position - [length_m / 2, 0, 0], position + [length_m / 2, 0, 0]]),
        width_max_m=0.002,
        width_mean_m=0.001,
    )


def store_views(session: Session, *, flight: Flight, run: ProcessingRun, views: Sequence[Sequence[Observation]]):
    """Store one frame's observations per entry of `views` (frame i sees views[i]) as `run`'s detections, fused
    by the default pipeline into findings, as an ingest stores them. Returns the findings, by id."""
    pipeline = PipelineChoice().resolve()
    box = Detection(kind="crack", confidence=0.9, bbox=(10, 10, 20, 12), mask=np.ones((2, 10), dtype=bool))
    results = [
        FrameResult(index=index, detections=(box,) * len(seen), observations=tuple(seen))
        for index, seen in enumerate(views)
    ]
    store_results(
        session,
        run=run,
        pipeline=pipeline,
        frame_ids=[frame.id for frame in flight.frames[: len(views)]],
        results=results,
        fused=pipeline.fuse(results),
    )
    return sorted(run.findings, key=lambda f: f.id)


def add_finding(
    session: Session,
    *,
    flight: Flight,
    run: ProcessingRun,
    x: float,
    length_mm: float | None,
    length_sigma_mm: float | None,
    y: float = 0.0,
    z: float = 1.0,
    confidence: float = 0.9,
    **columns,
) -> Finding:
    """A crack finding written directly, centred at (x, y, z), length_mm long (its line along world x, unless
    `columns` gives a polyline); `columns`: the review's (disposition, severity, notes, status) or any other."""
    half = (length_mm or 0.0) / 2000.0
    finding = Finding(
        flight=flight,
        run=run,
        kind="crack",
        x=x,
        y=y,
        z=z,
        length_mm=length_mm,
        length_sigma_mm=length_sigma_mm,
        confidence=confidence,
        detector_confidence=confidence,
        observation_count=5,
        polyline=columns.pop("polyline", [[x - half, y, z], [x + half, y, z]]),
        status=columns.pop("status", "new"),
        **columns,
    )
    session.add(finding)
    session.flush()
    return finding
