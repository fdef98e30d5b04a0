"""The one domain model (SQLAlchemy 2.0). Alembic migrations in alembic/versions mirror it."""
from __future__ import annotations

from datetime import datetime, timezone
from typing import Any

from sqlalchemy import JSON, DateTime, Float, ForeignKey, Integer, LargeBinary, String, Text, UniqueConstraint
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship


def utcnow() -> datetime:
    return datetime.now(timezone.utc)


class Base(DeclarativeBase):
    type_annotation_map = {dict[str, Any]: JSON, list[Any]: JSON}


class Structure(Base):
    """The thing inspected: an aircraft by tail number, a bridge span, a scene."""

    __tablename__ = "structures"
    __table_args__ = (UniqueConstraint("kind", "identifier"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[str] = mapped_column(String(40))
    identifier: Mapped[str] = mapped_column(String(200))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)

    flights: Mapped[list[Flight]] = relationship(back_populates="structure")


class Flight(Base):
    """One recording of one structure, with the pipeline that processed it."""

    __tablename__ = "flights"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    structure_id: Mapped[int] = mapped_column(ForeignKey("structures.id"))
    source_path: Mapped[str] = mapped_column(Text)
    source_format: Mapped[str] = mapped_column(String(40))
    # ingesting -> complete | failed; only complete flights are shown as ready.
    status: Mapped[str] = mapped_column(String(20), default="ingesting")
    frame_count: Mapped[int] = mapped_column(Integer, default=0)
    artefact_dir: Mapped[str] = mapped_column(Text)
    pipeline: Mapped[dict[str, Any]] = mapped_column(JSON)
    fusion_gate_m: Mapped[float] = mapped_column(Float)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    completed_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))

    structure: Mapped[Structure] = relationship(back_populates="flights")
    camera: Mapped[Camera] = relationship(back_populates="flight", cascade="all, delete-orphan", uselist=False)
    frames: Mapped[list[Frame]] = relationship(
        back_populates="flight", cascade="all, delete-orphan", order_by="Frame.index"
    )
    findings: Mapped[list[Finding]] = relationship(back_populates="flight", cascade="all, delete-orphan")


class Camera(Base):
    """Intrinsics (pixels) and the camera-to-body extrinsic of a flight's camera."""

    __tablename__ = "cameras"

    id: Mapped[int] = mapped_column(primary_key=True)
    flight_id: Mapped[int] = mapped_column(ForeignKey("flights.id", ondelete="CASCADE"), unique=True)
    fx: Mapped[float] = mapped_column(Float)
    fy: Mapped[float] = mapped_column(Float)
    cx: Mapped[float] = mapped_column(Float)
    cy: Mapped[float] = mapped_column(Float)
    width: Mapped[int] = mapped_column(Integer)
    height: Mapped[int] = mapped_column(Integer)
    depth_scale: Mapped[float] = mapped_column(Float)
    camera_to_body: Mapped[list[Any]] = mapped_column(JSON)  # 4x4 row-major

    flight: Mapped[Flight] = relationship(back_populates="camera")


class Frame(Base):
    """One frame of a flight: time, body-to-world pose and the stored images (paths relative to the data dir)."""

    __tablename__ = "frames"
    __table_args__ = (UniqueConstraint("flight_id", "index"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    flight_id: Mapped[int] = mapped_column(ForeignKey("flights.id", ondelete="CASCADE"), index=True)
    index: Mapped[int] = mapped_column(Integer)
    timestamp: Mapped[float] = mapped_column(Float)
    body_to_world: Mapped[list[Any]] = mapped_column(JSON)  # 4x4 row-major
    colour_path: Mapped[str] = mapped_column(Text)
    depth_path: Mapped[str | None] = mapped_column(Text)

    flight: Mapped[Flight] = relationship(back_populates="frames")
    detections: Mapped[list[Detection]] = relationship(back_populates="frame", cascade="all, delete-orphan")


class Detection(Base):
    """A detector's output on one frame, with the exact parameters used and, where depth allowed, its 3D point."""

    __tablename__ = "detections"

    id: Mapped[int] = mapped_column(primary_key=True)
    frame_id: Mapped[int] = mapped_column(ForeignKey("frames.id", ondelete="CASCADE"), index=True)
    detector: Mapped[str] = mapped_column(String(80))
    params: Mapped[dict[str, Any]] = mapped_column(JSON)
    kind: Mapped[str] = mapped_column(String(40))
    confidence: Mapped[float] = mapped_column(Float)
    x0: Mapped[int] = mapped_column(Integer)
    y0: Mapped[int] = mapped_column(Integer)
    x1: Mapped[int] = mapped_column(Integer)
    y1: Mapped[int] = mapped_column(Integer)
    mask_png: Mapped[bytes] = mapped_column(LargeBinary)  # binary PNG of the bbox-sized mask
    x: Mapped[float | None] = mapped_column(Float)
    y: Mapped[float | None] = mapped_column(Float)
    z: Mapped[float | None] = mapped_column(Float)
    depth_m: Mapped[float | None] = mapped_column(Float)
    length_mm: Mapped[float | None] = mapped_column(Float)
    truncated: Mapped[bool] = mapped_column(default=False)

    frame: Mapped[Frame] = relationship(back_populates="detections")


class Finding(Base):
    """A fused defect: one physical crack seen in one or more detections."""

    __tablename__ = "findings"

    id: Mapped[int] = mapped_column(primary_key=True)
    flight_id: Mapped[int] = mapped_column(ForeignKey("flights.id", ondelete="CASCADE"), index=True)
    kind: Mapped[str] = mapped_column(String(40))
    x: Mapped[float] = mapped_column(Float)
    y: Mapped[float] = mapped_column(Float)
    z: Mapped[float] = mapped_column(Float)
    length_mm: Mapped[float | None] = mapped_column(Float)
    confidence: Mapped[float] = mapped_column(Float)
    observation_count: Mapped[int] = mapped_column(Integer)
    status: Mapped[str] = mapped_column(String(40), default="new")
    version: Mapped[int] = mapped_column(Integer, default=1)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow, onupdate=utcnow)

    flight: Mapped[Flight] = relationship(back_populates="findings")
    detections: Mapped[list[Detection]] = relationship(secondary="finding_detections", order_by="Detection.id")

    __mapper_args__ = {"version_id_col": version}


class FindingDetection(Base):
    """Which detections were fused into which finding."""

    __tablename__ = "finding_detections"

    finding_id: Mapped[int] = mapped_column(ForeignKey("findings.id", ondelete="CASCADE"), primary_key=True)
    detection_id: Mapped[int] = mapped_column(ForeignKey("detections.id", ondelete="CASCADE"), primary_key=True)


class ReviewEvent(Base):
    """Append-only history of review changes to a finding: who changed which field, from what to what, when."""

    __tablename__ = "review_events"

    id: Mapped[int] = mapped_column(primary_key=True)
    finding_id: Mapped[int] = mapped_column(ForeignKey("findings.id", ondelete="CASCADE"), index=True)
    actor: Mapped[str] = mapped_column(String(120))
    field: Mapped[str] = mapped_column(String(60))
    before: Mapped[str | None] = mapped_column(Text)
    after: Mapped[str | None] = mapped_column(Text)
    at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
