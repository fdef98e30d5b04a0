"""What the PDF draws beyond the rows: the location diagram of the flight and a page per finding that needs action,
read from the database and the flight's stored frames."""

from __future__ import annotations

import base64
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from iiw.server.errors import NotFound
from iiw.server.frames.storage import FlightStore, encode_jpeg
from iiw.server.models import Camera, Finding, Flight, Frame, SecondOpinion
from iiw.server.reports.diagram import CameraView, location_diagram
from iiw.server.reports.images import context_view, millimetres_per_pixel, points_png, report_crop
from iiw.server.reviews.crops import enhancement_chain
from iiw.server.structures.frame import StructureFrame

CROPS_PER_FINDING = 3


def camera_view(session: Session, *, flight: Flight) -> CameraView:
    """The flight's mean camera directions, over its frames' poses."""
    camera = session.scalar(select(Camera).where(Camera.flight_id == flight.id))
    camera_to_body = np.eye(4) if camera is None else np.array(camera.camera_to_body, float)
    poses = [
        np.array(pose, float)
        for pose in session.scalars(select(Frame.body_to_world).where(Frame.flight_id == flight.id))
    ]
    return CameraView.of(np.array([pose @ camera_to_body for pose in poses]).reshape(-1, 4, 4))


def diagram(
    session: Session, *, flight: Flight, frame: StructureFrame, rows: list[dict[str, Any]], data_dir: Path
) -> dict[str, Any]:
    """The location diagram's layout (server.reports.diagram) over the flight's point cloud, a marker per row, with
    the cloud as a picture ("cloud_image", a PNG data URI of the diagram's size)."""
    try:
        cloud, _ = FlightStore(data_dir, flight.artefact_dir).load_structure()
    except NotFound:  # a flight without its point cloud still gets a diagram of its findings
        cloud = np.zeros((0, 3))
    findings = [{"id": r["id"], "status": r["status"], "world": (r["x_m"], r["y_m"], r["z_m"])} for r in rows]
    layout = location_diagram(frame, camera_view(session, flight=flight), findings=findings, cloud=cloud)
    picture = points_png(np.array(layout["cloud"]), width=layout["width"], height=layout["height"])
    return {**layout, "cloud_image": "data:image/png;base64," + base64.b64encode(picture).decode()}


def finding_page(session: Session, row: dict[str, Any], *, data_dir: Path, start: float) -> dict[str, Any]:
    """A finding's page: its row, the frame of its most confident detection with the finding boxed, and clean crops
    (raw, and enhanced when the run enhanced its frames) of its most confident detections, each with its frame's
    number, time from the flight's start and scale."""
    finding = session.get_one(Finding, row["id"])
    camera = session.scalar(select(Camera).where(Camera.flight_id == finding.flight_id))
    fx = 0.0 if camera is None else camera.fx
    best = sorted(finding.detections, key=lambda d: (-d.confidence, d.id))[:CROPS_PER_FINDING]
    crops = []
    for detection in sorted(best, key=lambda d: d.frame.index):
        mm_per_px = millimetres_per_pixel(detection, fx=fx)
        crops.append(
            {
                "frame": detection.frame.index + 1,
                "t_s": detection.frame.timestamp - start,
                "confidence": detection.confidence,
                "mm_per_px": mm_per_px,
                "raw": _data_uri(encode_jpeg(report_crop(data_dir, detection, view="raw", fx=fx))),
                "enhanced": (
                    _data_uri(encode_jpeg(report_crop(data_dir, detection, view="enhanced", fx=fx)))
                    if enhancement_chain(detection).steps
                    else None
                ),
            }
        )
    context = None
    if best:
        context = {
            "frame": best[0].frame.index + 1,
            "t_s": best[0].frame.timestamp - start,
            "image": _data_uri(encode_jpeg(context_view(data_dir, best[0]))),
        }
    opinions = list(
        session.scalars(select(SecondOpinion).where(SecondOpinion.finding_id == finding.id).order_by(SecondOpinion.id))
    )
    return {"row": row, "context": context, "crops": crops, "opinions": opinions}


def _data_uri(jpeg: bytes) -> str:
    return "data:image/jpeg;base64," + base64.b64encode(jpeg).decode()
