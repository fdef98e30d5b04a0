"""What a flight's 3D scene shows, read from the database and the flight's stored artefacts."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from iiw.server.errors import Conflict
from iiw.server.findings.service import list_findings
from iiw.server.frames.service import list_frames
from iiw.server.frames.storage import FlightStore
from iiw.server.models import Flight, Rivet
from iiw.server.runs.service import reported_run_id


@dataclass(frozen=True)
class Marker:
    """What the scene shows of one finding. position: (3,) metres, world frame."""

    finding_id: int
    kind: str
    confidence: float
    length_mm: float | None
    status: str
    position: tuple[float, float, float]
    # The crack's line, [[x, y, z], ...] metres in the world, when localization measured it.
    polyline: list[list[float]] | None = None

    def describe(self) -> str:
        length = "not measured" if self.length_mm is None else f"{self.length_mm:.1f} mm"
        x, y, z = self.position
        return (
            f"**Finding F{self.finding_id}** — {self.kind}\n\n"
            f"Confidence {self.confidence:.0%} · length {length} · status *{self.status}*\n\n"
            f"Position x {x:.3f}, y {y:.3f}, z {z:.3f} m"
        )


@dataclass(frozen=True)
class SceneContent:
    """Everything a flight's scene draws.

    points: (N, 3) float32 metres, colours: (N, 3) uint8; camera_to_world: (F, 4, 4) float64 per frame;
    fov_y: vertical field of view in radians; aspect: width / height.
    """

    points: np.ndarray
    colours: np.ndarray
    camera_to_world: np.ndarray
    fov_y: float
    aspect: float
    markers: list[Marker]
    rivets: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (R, 3) metres, world frame
    # A loaded structure model: (V, 3) float32 world vertices and (T, 3) int32 faces, or None.
    structure_model: tuple[np.ndarray, np.ndarray] | None = None


def load_scene_content(session: Session, *, data_dir: Path, flight: Flight) -> SceneContent:
    """Read a complete flight's structure.npz, poses, camera and findings; Conflict if it is not ready."""
    if flight.status not in ("complete", "live") or flight.camera is None:
        raise Conflict(f"flight {flight.name!r} is {flight.status}, so it has no 3D scene yet")
    store = FlightStore(data_dir, flight.artefact_dir)
    # A live flight's structure model is fused when its session ends: until then its scene shows the camera path
    # and the findings so far (SceneServers.refresh keeps them up to date).
    points, colours = (
        store.load_structure()
        if flight.status == "complete"
        else (np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint8))
    )
    camera = flight.camera
    camera_to_body = np.asarray(camera.camera_to_body, dtype=np.float64)
    frames = list_frames(session, flight_id=flight.id)
    poses = [np.asarray(f.body_to_world, dtype=np.float64) @ camera_to_body for f in frames]
    markers = [
        Marker(f.id, f.kind, f.confidence, f.length_mm, f.status, (f.x, f.y, f.z), f.polyline)
        for f in list_findings(session, flight_id=flight.id, include_weak=True)  # the panel's slider filters
    ]
    return SceneContent(
        rivets=_rivet_positions(session, flight.id),
        points=points,
        colours=colours,
        camera_to_world=np.array(poses).reshape(-1, 4, 4),
        fov_y=2.0 * math.atan(camera.height / (2.0 * camera.fy)),
        aspect=camera.width / camera.height,
        markers=markers,
        structure_model=store.load_structure_model(),
    )


def _rivet_positions(session: Session, flight_id: int) -> np.ndarray:
    """(R, 3) world positions of the located rivets of the flight's latest complete run."""
    query = select(Rivet.x, Rivet.y, Rivet.z).where(
        Rivet.flight_id == flight_id, Rivet.run_id == reported_run_id(session, flight_id=flight_id)
    )
    rows = session.execute(query).all()
    return np.array([row for row in rows if None not in row], dtype=np.float64).reshape(-1, 3)
