"""What a flight's 3D scene shows, read from the database and the flight's stored artefacts."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from iiw.pipelines.geometry.thinning import thin_points
from iiw.server.config import Settings
from iiw.server.errors import Conflict
from iiw.server.findings.service import list_findings, weak_evidence
from iiw.server.frames.storage import FlightStore
from iiw.server.models import Flight, Frame, Rivet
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
    # Below its run's reporting threshold (findings.service.weak_evidence): hidden, as in the queue, until reviewed.
    weak: bool = False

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
    rivet_ids: tuple[int, ...] = ()  # the database id of each row of `rivets`
    # The voxel edge (metres) `points` were thinned to, one point a voxel, to fit the point budget; None: whole.
    point_spacing_m: float | None = None
    # A loaded structure model: (V, 3) float32 world vertices and (T, 3) int32 faces, or None.
    structure_model: tuple[np.ndarray, np.ndarray] | None = None


# What a browser without a strong GPU still turns smoothly: IIW_SCENE_MAX_POINTS's default.
DEFAULT_MAX_POINTS: int = Settings.model_fields["scene_max_points"].default


def load_scene_content(
    session: Session, *, data_dir: Path, flight: Flight, max_points: int = DEFAULT_MAX_POINTS
) -> SceneContent:
    """Read a complete flight's structure.npz, poses, camera and findings; Conflict if it is not ready.
    A structure of more than `max_points` points is thinned to at most that many (pipelines.geometry.thinning)."""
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
    thinned = thin_points(points, colours, max_points=max_points)
    camera = flight.camera
    camera_to_body = np.asarray(camera.camera_to_body, dtype=np.float64)
    # The poses alone, not each frame's whole row: a long flight has tens of thousands.
    body_to_world = session.scalars(
        select(Frame.body_to_world).where(Frame.flight_id == flight.id).order_by(Frame.index)
    ).all()
    poses = np.asarray(body_to_world, dtype=np.float64).reshape(-1, 4, 4) @ camera_to_body
    markers = [
        Marker(f.id, f.kind, f.confidence, f.length_mm, f.status, (f.x, f.y, f.z), f.polyline, weak_evidence(f))
        for f in list_findings(session, flight_id=flight.id, include_weak=True)  # each view's filter picks
    ]
    rivet_ids, rivets = _located_rivets(session, flight.id)
    return SceneContent(
        rivets=rivets,
        rivet_ids=rivet_ids,
        points=thinned.points,
        colours=thinned.colours,
        point_spacing_m=thinned.voxel_m,
        camera_to_world=poses,
        fov_y=2.0 * math.atan(camera.height / (2.0 * camera.fy)),
        aspect=camera.width / camera.height,
        markers=markers,
        structure_model=store.load_structure_model(),
    )


def _located_rivets(session: Session, flight_id: int) -> tuple[tuple[int, ...], np.ndarray]:
    """The ids and (R, 3) world positions of the located rivets of the flight's reported run."""
    query = select(Rivet.id, Rivet.x, Rivet.y, Rivet.z).where(
        Rivet.flight_id == flight_id, Rivet.run_id == reported_run_id(session, flight_id=flight_id)
    )
    rows = [row for row in session.execute(query).all() if None not in row]
    return tuple(row[0] for row in rows), np.array([row[1:] for row in rows], dtype=np.float64).reshape(-1, 3)
