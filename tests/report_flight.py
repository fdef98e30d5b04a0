"""A flight built by hand for the report's tests, so every number is known: a camera 1 m in front of a fuselage
side, looking back along the world's -y (image right is world -x: a diagram drawn in world x would be the mirror
image), two frames on a 2011 recording's clock, four findings placed in the world with their detections, and a
structure frame of stations (inches, STA 500 at the origin), stringers (one every 200 mm, numbered downwards, S-10
at the origin) and buttlines."""

from __future__ import annotations

import cv2
import numpy as np

from iiw.server.db import make_engine, session_factory, transaction
from iiw.server.frames.storage import FlightStore, encode_mask_png
from iiw.server.models import Camera, Detection, Finding, Flight, Frame, ProcessingRun, Structure

WIDTH, HEIGHT, FX, CX, CY = 320, 240, 300.0, 160.0, 120.0
CAMERA_AT = np.array([0.0, 1.0, 0.0])
# Camera axes in the world (columns): x (image right) = world -x, y (image down) = world -z, z (forward) = world -y.
CAMERA_ROTATION = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]]).T
RECORDED = 1305031453.36  # 2011-05-10 12:44:13 UTC, on the recording's clock
FRAME_TIMES = (RECORDED, RECORDED + 0.5)
COVARIANCE = np.diag([1e-6, 4e-6, 9e-6])  # 1, 2 and 3 mm along world x, y, z

STRUCTURE_FRAME = {
    "kind": "aircraft",
    "description": "SRM 53-00-00 fuselage datum",
    "origin": [0.0, 0.0, 0.0],
    "axes": [
        {"name": "station", "label": "STA", "direction": [1, 0, 0], "unit": "in", "at_origin": 500},
        {"name": "stringer", "label": "S", "direction": [0, 0, -1], "unit": "count", "pitch_mm": 200, "at_origin": 10},
        {"name": "buttline", "label": "BL", "direction": [0, 2, 0], "unit": "in"},
    ],
}
HEADER = {
    "aircraft_type": "A320-214",
    "aircraft_serial": "MSN 4711",
    "registration": "D-AIZA",
    "zone": "191 lower shell",
    "task_card": "TC 531001-01",
    "references": "AMM 05-51-11, SRM 53-10-00",
    "method": "detailed_visual",
    "equipment": "IIW drone, RGB-D camera",
    "lighting": "hangar LED, 1000 lx",
    "inspector": "A. Kowalski",
    "inspector_qualification": "B1 licence 12345",
    "work_orders": "NRC 2026-0042",
}
# name -> world position (m), the finding's review, and the pixel box of its crack in both frames.
FINDINGS = {
    "left": ((0.254, 0.0, 0.1), {"disposition": "confirmed_crack", "severity": "critical", "notes": "at a rivet"}),
    "right": ((-0.2, 0.0, 0.1), {"disposition": "needs_ndi", "notes": "eddy current"}),
    "cosmetic": ((0.0, 0.0, -0.15), {"disposition": "scratch", "severity": "minor"}),
    "unreviewed": ((0.1, 0.0, -0.1), {"severity": "major"}),
}


def project(world) -> tuple[float, float]:
    """Pixel (u, v) of a world point in the camera."""
    x, y, z = CAMERA_ROTATION.T @ (np.asarray(world) - CAMERA_AT)
    return FX * x / z + CX, FX * y / z + CY


def build_flight(settings) -> dict[str, int]:
    """The flight, its frames and four findings; their ids by name (and the flight's under "flight")."""
    rng = np.random.default_rng(7)
    body_to_world = np.eye(4)
    body_to_world[:3, :3], body_to_world[:3, 3] = CAMERA_ROTATION, CAMERA_AT
    colour = rng.integers(150, 190, (HEIGHT, WIDTH, 3), dtype=np.uint8)
    boxes = {}
    for name, (world, _) in FINDINGS.items():
        u, v = (round(c) for c in project(world))
        boxes[name] = (u - 15, v - 5, u + 15, v + 5)
        cv2.line(colour, (u - 12, v - 2), (u + 12, v + 2), (40, 40, 40), 2)
    store = FlightStore(settings.data_dir, "flights/hand-built")
    engine = make_engine(settings.resolved_database_url)
    try:
        with transaction(session_factory(engine)) as session:
            flight = Flight(
                name="hand-built",
                structure=Structure(kind="aircraft", identifier="D-AIZA"),
                source_path="/nowhere",
                source_format="native",
                status="complete",
                frame_count=len(FRAME_TIMES),
                artefact_dir="flights/hand-built",
                pipeline={},
                fusion_gate_m=0.15,
                camera=Camera(
                    fx=FX,
                    fy=FX,
                    cx=CX,
                    cy=CY,
                    width=WIDTH,
                    height=HEIGHT,
                    depth_scale=1000.0,
                    camera_to_body=np.eye(4).tolist(),
                ),
            )
            run = ProcessingRun(number=1, status="complete", pipeline={}, frame_count=len(FRAME_TIMES))
            flight.runs.append(run)
            frames = []
            for index, timestamp in enumerate(FRAME_TIMES):
                colour_path, depth_path = store.save_frame(index, colour, np.ones((HEIGHT, WIDTH), np.float32))
                frames.append(
                    Frame(
                        index=index,
                        timestamp=timestamp,
                        body_to_world=body_to_world.tolist(),
                        colour_path=colour_path,
                        depth_path=depth_path,
                    )
                )
            flight.frames = frames
            session.add(flight)
            ids = {}
            for name, (world, _) in FINDINGS.items():
                x0, y0, x1, y1 = boxes[name]
                detections = [
                    Detection(
                        frame=frame,
                        run=run,
                        detector="baseline",
                        params={},
                        kind="crack",
                        confidence=0.9 - 0.1 * k,
                        x0=x0,
                        y0=y0,
                        x1=x1,
                        y1=y1,
                        mask_png=encode_mask_png(np.ones((y1 - y0, x1 - x0), bool)),
                        x=world[0],
                        y=world[1],
                        z=world[2],
                        depth_m=1.0,
                        length_mm=80.0,
                    )
                    for k, frame in enumerate(frames)
                ]
                finding = Finding(
                    flight=flight,
                    run=run,
                    kind="crack",
                    x=world[0],
                    y=world[1],
                    z=world[2],
                    length_mm=80.4,
                    length_sigma_mm=1.6,
                    width_max_mm=0.62,
                    width_mean_mm=0.41,
                    confidence=0.95,
                    observation_count=2,
                    covariance=COVARIANCE.tolist(),
                    detections=detections,
                )
                session.add(finding)
                session.flush()
                ids[name] = finding.id
            ids["flight"] = flight.id
            return ids
    finally:
        engine.dispose()
