"""Second opinion: every registered detector, run on every frame that saw a finding or a region, with its verdict
and the crop it saw kept as evidence.

Each detector looks at a window of the frame around the target (`_window`), not the whole frame, so that an
opinion from every detector on a dozen frames takes seconds. A detector "flags" the target on a frame when one of
its detections of the target's class (the finding's kind; a crack for a rivet or a region) overlaps the target's
box there (the finding's own observation box, or a region's projected circle); hits of other classes are kept in
the evidence and shown, but are no opinion on the target. Detectors that need more than one image (a stereo pair)
cannot run on stored mono frames and are named in the summary instead.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from iiw.pipelines import registry
from iiw.pipelines.enhance.chain import FilterChain
from iiw.pipelines.errors import PipelineError
from iiw.server.errors import BadInput, NotFound
from iiw.server.flights.service import get_flight
from iiw.server.frames.overlay import OverlayMark, draw_marks
from iiw.server.frames.service import list_frames
from iiw.server.frames.storage import encode_jpeg, load_colour
from iiw.server.models import Finding, Flight, Frame, Rivet, SecondOpinion, SecondOpinionVerdict
from iiw.server.reviews.crops import MARGIN_PX, enhancement_chain
from iiw.server.second_opinion.tally import DEFAULT_TARGET_KIND, headline, tally

MAX_FRAMES = 12  # frames per opinion, spread over those that saw the target, to bound the work
CONTEXT_PX = 96
MIN_WINDOW_PX = 256


@dataclass(frozen=True)
class Sighting:
    """A frame that saw the target, the target's box in it (x0, y0, x1, y1 px) and the chain to apply first."""

    frame: Frame
    box: tuple[int, int, int, int]
    chain: FilterChain


def second_opinion_on_finding(session: Session, *, data_dir: Path, finding_id: int, actor: str) -> SecondOpinion:
    """Run every detector on every frame that saw the finding; the opinion is stored (the caller commits)."""
    finding = session.get(Finding, finding_id)
    if finding is None:
        raise NotFound(f"no finding with id {finding_id}")
    sightings = [
        Sighting(d.frame, (d.x0, d.y0, d.x1, d.y1), enhancement_chain(d))
        for d in sorted(finding.detections, key=lambda d: d.frame.index)
    ]
    return _run(
        session,
        data_dir=data_dir,
        flight=finding.flight,
        finding_id=finding.id,
        target={"finding_id": finding.id},
        kind=finding.kind,
        sightings=sightings,
        actor=actor,
    )


def second_opinion_on_rivet(session: Session, *, data_dir: Path, rivet_id: int, actor: str) -> SecondOpinion:
    """Run every detector on every frame that saw the rivet, around its head as seen there (centre and radius in
    pixels, grown by the radius again so a crack running from it is inside); the opinion is stored."""
    rivet = session.get(Rivet, rivet_id)
    if rivet is None:
        raise NotFound(f"no rivet with id {rivet_id}")
    flight = session.get_one(Flight, rivet.flight_id)
    chain = FilterChain.of(list(flight.default_chain or []))
    sightings = []
    for seen in sorted(rivet.sightings, key=lambda s: s.frame_id):
        frame = session.get_one(Frame, seen.frame_id)
        r = 2.0 * seen.radius_px
        box = (
            max(0, int(seen.u - r)),
            max(0, int(seen.v - r)),
            min(flight.camera.width, int(np.ceil(seen.u + r))),
            min(flight.camera.height, int(np.ceil(seen.v + r))),
        )
        sightings.append(Sighting(frame, box, chain))
    if not sightings:
        raise BadInput(f"rivet {rivet_id} has no sightings to look at")
    return _run(
        session,
        data_dir=data_dir,
        flight=flight,
        finding_id=None,
        target={"rivet_id": rivet_id},
        kind=DEFAULT_TARGET_KIND,
        sightings=sightings,
        actor=actor,
    )


def second_opinion_on_region(
    session: Session, *, data_dir: Path, flight_ref: int | str, center: list[float], radius_m: float, actor: str
) -> SecondOpinion:
    """Run every detector on every frame whose camera saw the sphere (`center`, world metres; `radius_m`) in view
    and unoccluded by the stored depth; BadInput when no frame did."""
    flight = get_flight(session, flight_ref)
    if len(center) != 3 or radius_m <= 0:
        raise BadInput("a region needs a center [x, y, z] in metres and a positive radius_m")
    chain = FilterChain.of(list(flight.default_chain or []))
    sightings = [
        Sighting(frame, box, chain)
        for frame in list_frames(session, flight_id=flight.id)
        if (box := _projected_box(flight, frame, np.asarray(center, float), radius_m, data_dir)) is not None
    ]
    if not sightings:
        raise BadInput(f"no frame of flight {flight.name!r} saw the point {center} unoccluded")
    return _run(
        session,
        data_dir=data_dir,
        flight=flight,
        finding_id=None,
        target={"center": [float(v) for v in center], "radius_m": radius_m},
        kind=DEFAULT_TARGET_KIND,
        sightings=sightings,
        actor=actor,
    )


def _run(
    session: Session,
    *,
    data_dir: Path,
    flight: Flight,
    finding_id: int | None,
    target: dict[str, Any],
    kind: str,
    sightings: list[Sighting],
    actor: str,
) -> SecondOpinion:
    if len(sightings) > MAX_FRAMES:
        keep = np.linspace(0, len(sightings) - 1, MAX_FRAMES).round().astype(int)
        sightings = [sightings[i] for i in sorted(set(keep))]
    detectors = registry.entries("detector")
    runnable = [d for d in detectors if not d.inputs]
    opinion = SecondOpinion(flight_id=flight.id, finding_id=finding_id, target=target, requested_by=actor, summary="")
    unavailable: dict[str, str] = {}  # detector -> why it could not run (e.g. its model file is not installed)
    for sighting in sightings:
        image = load_colour(data_dir, sighting.frame.colour_path)
        enhanced = sighting.chain.apply(image)[0] if sighting.chain.steps else image
        wx0, wy0, wx1, wy1 = _window(sighting.box, width=image.shape[1], height=image.shape[0])
        window = np.ascontiguousarray(enhanced[wy0:wy1, wx0:wx1])
        for detector in runnable:
            if detector.name in unavailable:
                continue
            params = detector.validate({})
            try:
                found = [_shifted(d, wx0, wy0) for d in detector.run(window, params).detections]
            except PipelineError as error:
                unavailable[detector.name] = str(error)
                continue
            opinion.verdicts.append(_verdict(detector.name, params.model_dump(), sighting, image, found, kind=kind))
    opinion.verdicts[:] = [v for v in opinion.verdicts if v.detector not in unavailable]
    opinion.summary = _summary(
        opinion.verdicts, kind=kind, skipped=[d.name for d in detectors if d.inputs], unavailable=unavailable
    )
    session.add(opinion)
    session.flush()
    return opinion


def _window(box: tuple[int, int, int, int], *, width: int, height: int) -> tuple[int, int, int, int]:
    """The part of the frame the detectors look at: the target's box with CONTEXT_PX around it, at least
    MIN_WINDOW_PX on a side, clipped to the image. Much less work than the whole frame, with the crack inside."""
    x0, y0, x1, y1 = box
    grow_x = max(CONTEXT_PX, (MIN_WINDOW_PX - (x1 - x0)) // 2)
    grow_y = max(CONTEXT_PX, (MIN_WINDOW_PX - (y1 - y0)) // 2)
    return max(0, x0 - grow_x), max(0, y0 - grow_y), min(width, x1 + grow_x), min(height, y1 + grow_y)


def _shifted(detection, dx: int, dy: int):
    x0, y0, x1, y1 = detection.bbox
    return replace(detection, bbox=(x0 + dx, y0 + dy, x1 + dx, y1 + dy))


def _verdict(
    name: str, params: dict[str, Any], sighting: Sighting, image: np.ndarray, found: list, *, kind: str
) -> SecondOpinionVerdict:
    x0, y0, x1, y1 = sighting.box
    hits = [d for d in found if d.bbox[0] < x1 and d.bbox[2] > x0 and d.bbox[1] < y1 and d.bbox[3] > y0]
    same_kind = [d for d in hits if d.kind == kind]
    height, width = image.shape[:2]
    cx0, cy0 = max(0, x0 - MARGIN_PX), max(0, y0 - MARGIN_PX)
    cx1, cy1 = min(width, x1 + MARGIN_PX), min(height, y1 + MARGIN_PX)
    marks = [OverlayMark(bbox=d.bbox, mask=d.mask, label=f"{d.kind} {d.confidence:.0%}", fused=True) for d in hits]
    marks.append(OverlayMark(bbox=sighting.box, mask=np.zeros((y1 - y0, x1 - x0), bool), label=None, fused=False))
    crop = draw_marks(image, marks=marks)[cy0:cy1, cx0:cx1]
    evidence = {
        "target_box": list(sighting.box),
        "target_kind": kind,
        "hits": [
            {
                "kind": d.kind,
                "confidence": round(float(d.confidence), 4),
                "bbox": list(d.bbox),
                "pixels": int(np.count_nonzero(d.mask)),
            }
            for d in hits
        ],
        "detections_in_frame": len(found),
    }
    return SecondOpinionVerdict(
        detector=name,
        params=params,
        frame_index=sighting.frame.index,
        found=bool(same_kind),
        confidence=max((float(d.confidence) for d in same_kind), default=None),
        evidence=evidence,
        evidence_jpeg=encode_jpeg(np.ascontiguousarray(crop)),
    )


def _summary(
    verdicts: list[SecondOpinionVerdict], *, kind: str, skipped: list[str], unavailable: dict[str, str]
) -> str:
    tallies = tally(verdicts, kind=kind)
    text = headline(tallies, kind=kind)
    others = [f"{t.detector} sees {', '.join(sorted(t.other_kinds))}" for t in tallies if t.other_kinds]
    if others:
        text += f"; other classes, not counted: {'; '.join(others)}"
    if skipped:
        text += f"; not run (need a stereo pair): {', '.join(skipped)}"
    if unavailable:
        text += "; unavailable: " + "; ".join(f"{name} ({why})" for name, why in unavailable.items())
    return text


def _projected_box(
    flight: Flight, frame: Frame, center: np.ndarray, radius_m: float, data_dir: Path
) -> tuple[int, int, int, int] | None:
    """The box of the sphere's image in `frame`, if it is in view and the stored depth does not hide it."""
    camera = flight.camera
    camera_to_world = np.asarray(frame.body_to_world, float) @ np.asarray(camera.camera_to_body, float)
    local = np.linalg.inv(camera_to_world) @ np.append(center, 1.0)
    depth = local[2]
    if depth <= radius_m:
        return None
    u, v = camera.fx * local[0] / depth + camera.cx, camera.fy * local[1] / depth + camera.cy
    r = max(4.0, camera.fx * radius_m / depth)
    # Compared as floats first: a sphere just in front of the camera projects to infinity, which no int holds.
    if not (u - r > -1 and v - r > -1 and u + r <= camera.width and v + r <= camera.height):
        return None
    box = (int(u - r), int(v - r), int(np.ceil(u + r)), int(np.ceil(v + r)))
    if frame.depth_path:
        stored = cv2.imread(str(data_dir / frame.depth_path), cv2.IMREAD_UNCHANGED)
        measured = float(stored[int(v), int(u)]) / 1000.0 if stored is not None else 0.0
        if measured > 0 and measured < depth - max(0.05, 2 * radius_m):
            return None  # something nearer hides it
    return box


def opinions_of_rivet(session: Session, *, rivet_id: int) -> list[SecondOpinion]:
    query = (
        select(SecondOpinion)
        .where(SecondOpinion.target["rivet_id"].as_integer() == rivet_id)
        .order_by(SecondOpinion.id)
    )
    return list(session.scalars(query))


def opinions_of_finding(session: Session, *, finding_id: int) -> list[SecondOpinion]:
    if session.get(Finding, finding_id) is None:
        raise NotFound(f"no finding with id {finding_id}")
    query = select(SecondOpinion).where(SecondOpinion.finding_id == finding_id).order_by(SecondOpinion.id)
    return list(session.scalars(query))


def get_verdict(session: Session, *, opinion_id: int, verdict_id: int) -> SecondOpinionVerdict:
    verdict = session.get(SecondOpinionVerdict, verdict_id)
    if verdict is None or verdict.opinion_id != opinion_id:
        raise NotFound(f"second opinion {opinion_id} has no verdict {verdict_id}")
    return verdict
