"""A flight of any length, written straight into the database for the tests and benchmarks of long flights.

Running the detector over 10,000 frames takes most of an hour; what the console, the API and the 3D scene do with a
long flight does not depend on how its rows were found. So `make_large_flight` inserts the rows a complete ingest
leaves (a flight, its camera and run 1, frames, detections, findings with their evidence, a structure cloud) with
the models, in bulk, every frame sharing one small stored image. It takes seconds.

The flight is a straight pass at `STANDOFF_M` over a flat panel in the world plane z = 0, the camera looking down
(-z), at 30 frames a second and `SPEED_M_S`; finding i sits on the panel under frame `finding_frame(i)`.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from sqlalchemy import insert

from iiw.pipelines.flight import PipelineChoice
from iiw.pipelines.frames import CameraModel
from iiw.server.config import Settings
from iiw.server.db import make_engine, session_factory, transaction, upgrade
from iiw.server.flights.service import create_flight
from iiw.server.frames.storage import FlightStore, encode_jpeg, encode_mask_png
from iiw.server.models import Detection, Finding, FindingDetection, Frame, utcnow

LARGE_FRAMES = 10_000
LARGE_FINDINGS = 1_000
FRAME_RATE_HZ = 30.0
SPEED_M_S = 0.1
STANDOFF_M = 1.0
PANEL_WIDTH_M = 1.0
DETECTIONS_PER_FINDING = 3
# The camera looks straight down: its x along world x, its y along world -y, its optical axis along world -z.
CAMERA_TO_WORLD_ROTATION = np.diag([1.0, -1.0, -1.0])
CAMERA = CameraModel(fx=600.0, fy=600.0, cx=424.0, cy=240.0, width=848, height=480)


@dataclass(frozen=True)
class LargeFlight:
    """What `make_large_flight` wrote: the flight's id, and its frames, findings and structure points in number."""

    flight_id: int
    frames: int
    findings: int
    structure_points: int


def frame_timestamp(index: int) -> float:
    """Seconds: the recording's clock at frame `index`."""
    return 1_700_000_000.0 + index / FRAME_RATE_HZ


def camera_x(index: int) -> float:
    """World x (metres) of the camera at frame `index`; it flies along y = PANEL_WIDTH_M / 2 at z = STANDOFF_M."""
    return index * SPEED_M_S / FRAME_RATE_HZ


def finding_frame(number: int, *, frames: int, findings: int) -> int:
    """The frame above which finding `number` (0-based, in insertion order) lies: spread evenly along the flight."""
    return int((number + 0.5) * frames / findings)


def make_large_flight(
    settings: Settings,
    *,
    frames: int = LARGE_FRAMES,
    findings: int = LARGE_FINDINGS,
    structure_spacing_m: float = 0.006,
    seed: int = 17,
    name: str = "large-flight",
) -> LargeFlight:
    """Write a complete flight of `frames` frames and `findings` reported findings (each with
    DETECTIONS_PER_FINDING detections in consecutive frames) into the migrated database of `settings`, with a
    structure cloud on a `structure_spacing_m` grid over the panel the flight saw. Confidences are drawn from
    [0.55, 1) with `seed`, so every finding is reported (the default reporting threshold is 0.5) and the queue's
    order is the draw's."""
    rng = np.random.default_rng(seed)
    folder = f"flights/{uuid.uuid4().hex}"
    store = FlightStore(settings.data_dir, folder)
    colour_path = _write_shared_frame(store)
    points = _write_structure(store, frames=frames, spacing_m=structure_spacing_m, rng=rng)
    engine = make_engine(settings.resolved_database_url)
    try:
        with transaction(session_factory(engine)) as session:
            pipeline = PipelineChoice().resolve()
            flight, run = create_flight(
                session,
                name=name,
                structure={"kind": "aircraft", "identifier": "LARGE-1"},
                camera=CAMERA,
                pipeline=pipeline,
                source_path=f"/recordings/{name}",
                source_format="native",
                status="complete",
                artefact_dir=folder,
                frame_count=frames,
            )
            flight.frame_count = run.frames_done = frames
            run.status = "complete"
            flight.completed_at = run.completed_at = utcnow()
            session.flush()
            frame_ids = _insert_frames(session, flight_id=flight.id, frames=frames, colour_path=colour_path)
            _insert_findings(
                session,
                flight_id=flight.id,
                run_id=run.id,
                detector=pipeline.detector.name,
                frame_ids=frame_ids,
                findings=findings,
                rng=rng,
            )
            flight_id = flight.id
    finally:
        engine.dispose()
    return LargeFlight(flight_id=flight_id, frames=frames, findings=findings, structure_points=points)


def migrated_large_flight(database_url: str, data_dir: Path, **options) -> tuple[Settings, LargeFlight]:
    """Migrate the (empty) database at `database_url` and write the large flight into it, its files under
    `data_dir`; `options` go to make_large_flight."""
    upgrade(database_url)
    settings = Settings(data_dir=data_dir, database_url=database_url)
    return settings, make_large_flight(settings, **options)


def _write_shared_frame(store: FlightStore) -> str:
    """One small grey JPEG that every frame of the flight names (relative path)."""
    (store.root / "frames").mkdir(parents=True, exist_ok=True)
    image = np.full((CAMERA.height, CAMERA.width, 3), 150, np.uint8)
    cv2.line(image, (100, 240), (700, 260), (40, 40, 40), 3)
    (store.root / "frames" / "shared.jpg").write_bytes(encode_jpeg(image))
    return f"{store.relative}/frames/shared.jpg"


def _write_structure(store: FlightStore, *, frames: int, spacing_m: float, rng: np.random.Generator) -> int:
    """The panel under the flight as a grid of points `spacing_m` apart, grey with noise; returns their number."""
    xs = np.arange(0.0, camera_x(frames - 1) + spacing_m, spacing_m)
    ys = np.arange(0.0, PANEL_WIDTH_M + spacing_m / 2, spacing_m)
    grid_x, grid_y = np.meshgrid(xs, ys, indexing="ij")
    points = np.column_stack([grid_x.ravel(), grid_y.ravel(), np.zeros(grid_x.size)]).astype(np.float32)
    colours = np.clip(rng.normal(170, 12, size=(len(points), 1)), 0, 255).astype(np.uint8).repeat(3, axis=1)
    store.save_structure(points, colours)
    return len(points)


def _camera_to_world(index: int) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = CAMERA_TO_WORLD_ROTATION
    pose[:3, 3] = (camera_x(index), PANEL_WIDTH_M / 2, STANDOFF_M)
    return pose


def _insert_frames(session, *, flight_id: int, frames: int, colour_path: str) -> list[int]:
    """Insert the frames in one statement; their row ids, in frame order."""
    rows = [
        {
            "flight_id": flight_id,
            "index": index,
            "timestamp": frame_timestamp(index),
            "body_to_world": _camera_to_world(index).tolist(),  # the camera is the body (camera_to_body = I)
            "colour_path": colour_path,
            "depth_path": None,
        }
        for index in range(frames)
    ]
    return list(session.scalars(insert(Frame).returning(Frame.id, sort_by_parameter_order=True), rows))


def _insert_findings(
    session,
    *,
    flight_id: int,
    run_id: int,
    detector: str,
    frame_ids: list[int],
    findings: int,
    rng: np.random.Generator,
) -> None:
    frames = len(frame_ids)
    mask = encode_mask_png(np.ones((8, 40), bool))
    confidences = rng.uniform(0.55, 1.0, size=findings)
    lengths_mm = rng.uniform(5.0, 150.0, size=findings)
    across = rng.uniform(0.1, PANEL_WIDTH_M - 0.1, size=findings)
    finding_rows, detection_rows, seen_in = [], [], []
    for number in range(findings):
        centre = finding_frame(number, frames=frames, findings=findings)
        seen = [min(max(centre + k - 1, 0), frames - 1) for k in range(DETECTIONS_PER_FINDING)]
        x, y, half = camera_x(centre), float(across[number]), float(lengths_mm[number]) / 2000.0
        seen_in.append(seen)
        finding_rows.append(
            {
                "flight_id": flight_id,
                "run_id": run_id,
                "kind": "crack",
                "x": x,
                "y": y,
                "z": 0.0,
                "length_mm": float(lengths_mm[number]),
                "confidence": float(confidences[number]),
                "detector_confidence": float(confidences[number]),
                "observation_count": len(seen),
                "evidence": {
                    "frames_in_view": len(seen),
                    "frames_detected": len(seen),
                    "detected": seen,
                    "missed": [],
                    "occluded": [],
                    "unresolved": [],
                },
                "covariance": np.diag([1e-6, 1e-6, 4e-6]).tolist(),
                "width_max_mm": 0.3,
                "width_mean_mm": 0.2,
                "polyline": [[x - half, y, 0.0], [x + half, y, 0.0]],
                "status": "new",
                "version": 1,
                "created_at": utcnow(),
                "updated_at": utcnow(),
            }
        )
        for index in seen:
            detection_rows.append(
                {
                    "frame_id": frame_ids[index],
                    "run_id": run_id,
                    "detector": detector,
                    "params": {},
                    "kind": "crack",
                    "confidence": float(confidences[number]),
                    "x0": 400,
                    "y0": 236,
                    "x1": 440,
                    "y1": 244,
                    "mask_png": mask,
                    "x": x,
                    "y": y,
                    "z": 0.0,
                    "depth_m": STANDOFF_M,
                    "length_mm": float(lengths_mm[number]),
                    "truncated": False,
                }
            )
    finding_ids = list(
        session.scalars(insert(Finding).returning(Finding.id, sort_by_parameter_order=True), finding_rows)
    )
    detection_ids = iter(
        session.scalars(insert(Detection).returning(Detection.id, sort_by_parameter_order=True), detection_rows)
    )
    links = [
        {"finding_id": finding_id, "detection_id": next(detection_ids)}
        for finding_id, seen in zip(finding_ids, seen_in, strict=True)
        for _ in seen
    ]
    session.execute(insert(FindingDetection), links)
