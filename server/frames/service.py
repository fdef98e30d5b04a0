"""Frames of a flight: listing, their stored images, their detections and the annotated overlay."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from iiw.server.errors import NotFound
from iiw.server.frames.overlay import OverlayMark, draw_marks
from iiw.server.frames.storage import decode_mask_png, encode_jpeg, load_colour, read_bytes
from iiw.server.models import Camera, Detection, FindingDetection, Frame
from iiw.server.runs.service import reported_run_id


@dataclass(frozen=True)
class FrameDetection:
    """A stored detection with the finding it was fused into (None when it was not)."""

    detection: Detection
    finding_id: int | None


def list_frames(session: Session, *, flight_id: int, limit: int | None = None, offset: int = 0) -> list[Frame]:
    """The flight's frames in recording order: all of them, or at most `limit` from place `offset` (0-based) on."""
    query = select(Frame).where(Frame.flight_id == flight_id).order_by(Frame.index)
    return list(session.scalars(query.limit(limit).offset(offset)))


def frame_count(session: Session, *, flight_id: int) -> int:
    """How many frames the flight has stored."""
    return session.scalar(select(func.count(Frame.id)).where(Frame.flight_id == flight_id)) or 0


@dataclass(frozen=True)
class FrameTimeline:
    """A flight's frames in brief, however many they are: what the console's timeline and slider need without a
    record per frame.

    index_ranges: (first, last) recording indices, inclusive, of each run of consecutive stored frames, in order
    (a live session's dropped frames break a run). first_timestamp, last_timestamp: seconds (None without frames).
    bins: (first, last, detections, peak) per stretch of consecutive stored frames, by place (0-based) among them:
    at most the number asked for, equally long within one frame, covering every frame in order; `detections` the
    stretch's detections in the reported run, `peak` the most in one of its frames."""

    count: int
    index_ranges: list[tuple[int, int]]
    first_timestamp: float | None
    last_timestamp: float | None
    bins: list[tuple[int, int, int, int]]


def frame_timeline(session: Session, *, flight_id: int, bins: int) -> FrameTimeline:
    """The flight's FrameTimeline with at most `bins` bins (one per frame when it has no more frames than that)."""
    indices = np.fromiter(
        session.scalars(select(Frame.index).where(Frame.flight_id == flight_id).order_by(Frame.index)), dtype=np.int64
    )
    if not len(indices):
        return FrameTimeline(count=0, index_ranges=[], first_timestamp=None, last_timestamp=None, bins=[])
    breaks = np.flatnonzero(np.diff(indices) != 1) + 1  # places where a run of consecutive indices starts anew
    starts, ends = np.concatenate([[0], breaks]), np.concatenate([breaks - 1, [len(indices) - 1]])
    counts = detection_counts(session, flight_id=flight_id)
    per_frame = np.array([counts.get(int(index), 0) for index in indices], dtype=np.int64)
    edges = np.unique(np.linspace(0, len(indices), min(bins, len(indices)) + 1).astype(np.int64))
    firsts = edges[:-1]
    timestamps = select(Frame.timestamp).where(Frame.flight_id == flight_id)
    return FrameTimeline(
        count=len(indices),
        index_ranges=[(int(indices[a]), int(indices[b])) for a, b in zip(starts, ends, strict=True)],
        first_timestamp=session.scalar(timestamps.order_by(Frame.index).limit(1)),
        last_timestamp=session.scalar(timestamps.order_by(Frame.index.desc()).limit(1)),
        bins=[
            (int(first), int(last), int(total), int(peak))
            for first, last, total, peak in zip(
                firsts,
                edges[1:] - 1,
                np.add.reduceat(per_frame, firsts),
                np.maximum.reduceat(per_frame, firsts),
                strict=True,
            )
        ],
    )


def detection_counts(session: Session, *, flight_id: int) -> dict[int, int]:
    """Frame index -> number of detections of the latest complete run, for the frames of a flight that have any."""
    query = (
        select(Frame.index, func.count(Detection.id))
        .join(Detection, Detection.frame_id == Frame.id)
        .where(Frame.flight_id == flight_id, Detection.run_id == reported_run_id(session, flight_id=flight_id))
        .group_by(Frame.index)
    )
    return {index: count for index, count in session.execute(query)}


def get_frame(session: Session, *, flight_id: int, index: int) -> Frame:
    frame = session.scalar(select(Frame).where(Frame.flight_id == flight_id, Frame.index == index))
    if frame is None:
        count = frame_count(session, flight_id=flight_id)
        raise NotFound(f"flight {flight_id} has no frame {index} (it has {count} frames, from 0)")
    return frame


def camera_position(frame: Frame, camera: Camera) -> list[float]:
    """World position (metres) of the camera at `frame`: translation of body_to_world @ camera_to_body."""
    camera_to_world = np.asarray(frame.body_to_world, dtype=np.float64) @ np.asarray(camera.camera_to_body)
    return [float(v) for v in camera_to_world[:3, 3]]


def frame_detections(session: Session, *, frame: Frame) -> list[FrameDetection]:
    """A frame's detections in its flight's latest complete run, most confident first, each with its finding id."""
    query = (
        select(Detection, FindingDetection.finding_id)
        .outerjoin(FindingDetection, FindingDetection.detection_id == Detection.id)
        .where(Detection.frame_id == frame.id, Detection.run_id == reported_run_id(session, flight_id=frame.flight_id))
        .order_by(Detection.confidence.desc(), Detection.id)
    )
    return [FrameDetection(detection, finding_id) for detection, finding_id in session.execute(query)]


def frame_jpeg(*, data_dir: Path, frame: Frame) -> bytes:
    return read_bytes(data_dir, frame.colour_path)


def overlay_jpeg(session: Session, *, data_dir: Path, frame: Frame) -> bytes:
    """The frame as JPEG with its detections drawn.

    A finding seen several times in the frame is labelled once (finding id and confidence), at its most confident
    detection, so the labels stay legible; unfused detections are labelled with their confidence alone.
    """
    marks = []
    labelled: set[int] = set()
    for item in frame_detections(session, frame=frame):
        d = item.detection
        label: str | None = f"{d.confidence:.0%}"
        if item.finding_id is not None:
            label = None if item.finding_id in labelled else f"F{item.finding_id} {d.confidence:.0%}"
            labelled.add(item.finding_id)
        marks.append(
            OverlayMark(
                bbox=(d.x0, d.y0, d.x1, d.y1),
                mask=decode_mask_png(d.mask_png),
                label=label,
                fused=item.finding_id is not None,
            )
        )
    return encode_jpeg(draw_marks(load_colour(data_dir, frame.colour_path), marks=marks))
