"""The one domain model (SQLAlchemy 2.0). Alembic migrations in alembic/versions mirror it."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import (
    JSON,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
    text,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship
from sqlalchemy.types import TypeDecorator


def utcnow() -> datetime:
    return datetime.now(UTC)


# The status of a finding with no disposition yet (server/reviews sets the others).
UNREVIEWED = "new"


class UtcDateTime(TypeDecorator):
    """A timestamp stored in UTC and read back timezone-aware on every backend (SQLite keeps no offset, so
    without this the API would send offset-less times from SQLite and offset ones from PostgreSQL)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect) -> datetime | None:
        if value is None or value.tzinfo is None:
            return value  # a naive time is taken as UTC, as SQLite always did
        return value.astimezone(UTC)

    def process_result_value(self, value: datetime | None, dialect) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


class Base(DeclarativeBase):
    type_annotation_map = {dict[str, Any]: JSON, list[Any]: JSON}


class Structure(Base):
    """The thing inspected: an aircraft by tail number, a bridge span, a scene."""

    __tablename__ = "structures"
    __table_args__ = (UniqueConstraint("kind", "identifier"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[str] = mapped_column(String(40))
    identifier: Mapped[str] = mapped_column(String(200))
    created_at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)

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
    created_at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)
    completed_at: Mapped[datetime | None] = mapped_column(UtcDateTime())
    # Recordings and live sessions: the source's content hash (duplicate ingests are reported), and for
    # a live session (status live -> complete | failed) its last committed frame, the frames dropped by
    # back-pressure and why a session failed.
    source_fingerprint: Mapped[str | None] = mapped_column(String(80), index=True)
    last_frame_at: Mapped[datetime | None] = mapped_column(UtcDateTime())
    dropped_frames: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    status_detail: Mapped[str | None] = mapped_column(Text)
    # The filter chain ([{"name", "params"}, ...]) the inspector saved for this flight; new runs start from it.
    default_chain: Mapped[list[Any] | None] = mapped_column(JSON)
    # The number of the run the flight reports (findings list, exports, report): run 1, the ingest, until a lead
    # promotes another (server/runs/promotion.py); a run started later is a candidate until then.
    reported_run: Mapped[int] = mapped_column(Integer, default=1, server_default="1")
    # Whether the recording looks like a structure surface the detectors were built for (pipelines/domain.py,
    # DomainCheck.record()), computed at ingest; None when it was not checked.
    domain_check: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    # The report's header (server/reports/metadata.py, ReportMetadata) and the structure frame its positions are
    # given in (server/structures/frame.py, StructureFrame: origin and axes in this flight's world), as entered per
    # flight; None until entered (migration 0015_report_metadata).
    report_metadata: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    structure_frame: Mapped[dict[str, Any] | None] = mapped_column(JSON)

    structure: Mapped[Structure] = relationship(back_populates="flights")
    runs: Mapped[list[ProcessingRun]] = relationship(
        back_populates="flight", cascade="all, delete-orphan", order_by="ProcessingRun.number"
    )
    camera: Mapped[Camera] = relationship(back_populates="flight", cascade="all, delete-orphan", uselist=False)
    frames: Mapped[list[Frame]] = relationship(
        back_populates="flight", cascade="all, delete-orphan", order_by="Frame.index"
    )
    findings: Mapped[list[Finding]] = relationship(back_populates="flight", cascade="all, delete-orphan")


class ProcessingRun(Base):
    """One pass of a filter chain and a detector over a flight's stored frames, with its full provenance.

    Run 1 is the ingest. pipeline: {"filters": [{name, params, schema}], "detector": {name, params, schema},
    "fusion": {...}}. status: running -> complete | failed; a failed run keeps its error and no results.
    """

    __tablename__ = "processing_runs"
    __table_args__ = (UniqueConstraint("flight_id", "number"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    flight_id: Mapped[int] = mapped_column(ForeignKey("flights.id", ondelete="CASCADE"), index=True)
    number: Mapped[int] = mapped_column(Integer)
    status: Mapped[str] = mapped_column(String(20), default="running")
    pipeline: Mapped[dict[str, Any]] = mapped_column(JSON)
    frame_count: Mapped[int] = mapped_column(Integer, default=0)
    frames_done: Mapped[int] = mapped_column(Integer, default=0)
    error: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)
    completed_at: Mapped[datetime | None] = mapped_column(UtcDateTime())

    flight: Mapped[Flight] = relationship(back_populates="runs")
    detections: Mapped[list[Detection]] = relationship(back_populates="run", cascade="all, delete-orphan")
    findings: Mapped[list[Finding]] = relationship(back_populates="run", cascade="all, delete-orphan")


class Camera(Base):
    """A flight's whole camera (pipelines.frames.CameraModel): intrinsics (pixels), distortion, the camera-to-body
    extrinsic and, for a stereo rig, the right camera (server.flights.cameras converts)."""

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
    distortion: Mapped[list[Any]] = mapped_column(JSON, default=list, server_default="[]")  # OpenCV k1 k2 p1 p2...
    # The right camera of a stereo rig; all NULL for a single camera. right_from_left: 4x4 row-major, NULL for the
    # ideal rig (right_baseline_m along the left camera's +x).
    right_fx: Mapped[float | None] = mapped_column(Float, nullable=True)
    right_fy: Mapped[float | None] = mapped_column(Float, nullable=True)
    right_cx: Mapped[float | None] = mapped_column(Float, nullable=True)
    right_cy: Mapped[float | None] = mapped_column(Float, nullable=True)
    right_baseline_m: Mapped[float | None] = mapped_column(Float, nullable=True)
    right_distortion: Mapped[list[Any] | None] = mapped_column(JSON, nullable=True)
    right_from_left: Mapped[list[Any] | None] = mapped_column(JSON, nullable=True)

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
    # The right image of a stereo pair (colour is the left one), None for a mono recording.
    right_path: Mapped[str | None] = mapped_column(Text)

    flight: Mapped[Flight] = relationship(back_populates="frames")
    detections: Mapped[list[Detection]] = relationship(back_populates="frame", cascade="all, delete-orphan")


class Detection(Base):
    """A detector's output on one frame, with the exact parameters used and, where depth allowed, its 3D point."""

    __tablename__ = "detections"

    id: Mapped[int] = mapped_column(primary_key=True)
    frame_id: Mapped[int] = mapped_column(ForeignKey("frames.id", ondelete="CASCADE"), index=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("processing_runs.id", ondelete="CASCADE"), index=True)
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
    run: Mapped[ProcessingRun] = relationship(back_populates="detections")


class Finding(Base):
    """A fused defect: one physical crack seen in one or more detections."""

    __tablename__ = "findings"

    id: Mapped[int] = mapped_column(primary_key=True)
    flight_id: Mapped[int] = mapped_column(ForeignKey("flights.id", ondelete="CASCADE"), index=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("processing_runs.id", ondelete="CASCADE"), index=True)
    kind: Mapped[str] = mapped_column(String(40))
    x: Mapped[float] = mapped_column(Float)
    y: Mapped[float] = mapped_column(Float)
    z: Mapped[float] = mapped_column(Float)
    length_mm: Mapped[float | None] = mapped_column(Float)
    # 1-sigma of length_mm: the robust spread of the per-view lengths it was fused from
    # (pipelines.fusion.multiview.FusedCrack.length_sigma_m); None from one view, the ACIS method, or before 0013.
    length_sigma_mm: Mapped[float | None] = mapped_column(Float)
    # The calibrated probability that the finding is real, from its evidence (pipelines.evidence); the most
    # confident of its detections' own scores beside it.
    confidence: Mapped[float] = mapped_column(Float)
    detector_confidence: Mapped[float | None] = mapped_column(Float)
    observation_count: Mapped[int] = mapped_column(Integer)
    # pipelines.evidence.Evidence.record(): frames_in_view, frames_detected and the frame index lists (detected,
    # missed, occluded, unresolved). None for a finding stored before evidence was kept, or fused live.
    evidence: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    # Localization (pipelines.fusion.multiview.fuse_cracks): 3x3 row-major covariance of x, y, z in m^2; widths
    # across the crack; the crack's line as [[x, y, z], ...] world metres. None from the ACIS method.
    covariance: Mapped[list[Any] | None] = mapped_column(JSON)
    width_max_mm: Mapped[float | None] = mapped_column(Float)
    width_mean_mm: Mapped[float | None] = mapped_column(Float)
    polyline: Mapped[list[Any] | None] = mapped_column(JSON)
    status: Mapped[str] = mapped_column(String(40), default=UNREVIEWED)
    # The inspector's review (server/reviews): status follows the disposition; every change is a ReviewEvent.
    disposition: Mapped[str | None] = mapped_column(String(40))
    severity: Mapped[str | None] = mapped_column(String(20))
    notes: Mapped[str | None] = mapped_column(Text)
    version: Mapped[int] = mapped_column(Integer, default=1)
    # The reported run (its number) whose list still holds this finding of an earlier reported run, because that
    # run did not find it again; None while the finding's own run found it.
    not_found_again_in: Mapped[int | None] = mapped_column(Integer)
    # Set when a live session merged this reviewed finding into another: kept for its review history (the audit
    # trail cannot lose events), listed nowhere.
    archived_at: Mapped[datetime | None] = mapped_column(UtcDateTime())
    created_at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow, onupdate=utcnow)

    flight: Mapped[Flight] = relationship(back_populates="findings")
    run: Mapped[ProcessingRun] = relationship(back_populates="findings")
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
    at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)


class User(Base):
    """A person who signs in to the console. role: viewer < inspector < lead < admin (server/auth)."""

    __tablename__ = "users"
    __table_args__ = (Index("uq_users_lower_name", text("lower(name)"), unique=True),)

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(80), unique=True)
    password_hash: Mapped[str] = mapped_column(String(200))  # argon2id, never shown or logged
    role: Mapped[str] = mapped_column(String(20))
    created_at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)
    # Set when an admin disables the account (`iiw user disable`): it cannot sign in, its sessions are gone.
    disabled_at: Mapped[datetime | None] = mapped_column(UtcDateTime(), nullable=True)

    def __repr__(self) -> str:
        return f"User(name={self.name!r}, role={self.role!r})"


class AuthSession(Base):
    """A signed-in browser: the cookie holds a random token, the database only its SHA-256."""

    __tablename__ = "auth_sessions"

    token_hash: Mapped[str] = mapped_column(String(64), primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    csrf_token: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(UtcDateTime())

    user: Mapped[User] = relationship()


class LoginAttempt(Base):
    """One try at signing in, kept for rate limiting by account name and by client address."""

    __tablename__ = "login_attempts"
    __table_args__ = (
        Index("ix_login_attempts_name_at", "name", "at"),
        Index("ix_login_attempts_client_at", "client", "at"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(80))
    client: Mapped[str] = mapped_column(String(80))
    succeeded: Mapped[bool] = mapped_column()
    at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)


class LoginThrottle(Base):
    """When the next sign-in may be tried for one account name (key "name:<lower-case name>") or one client
    address (key "client:<address>"); claimed with a conditional UPDATE, so parallel tries cannot share one."""

    __tablename__ = "login_throttles"

    key: Mapped[str] = mapped_column(String(120), primary_key=True)
    failures: Mapped[int] = mapped_column(Integer, default=0)  # tries since the last success, or since a quiet spell
    next_try_at: Mapped[datetime] = mapped_column(UtcDateTime())


class Signoff(Base):
    """A lead's sign-off of a flight's inspection, shown in its report."""

    __tablename__ = "signoffs"

    id: Mapped[int] = mapped_column(primary_key=True)
    flight_id: Mapped[int] = mapped_column(ForeignKey("flights.id", ondelete="CASCADE"), index=True)
    signed_by: Mapped[str] = mapped_column(String(80))
    statement: Mapped[str] = mapped_column(Text)
    # The run signed and the hash of its reviews then (server/reports/signoff.py); None for a sign-off made before
    # they were kept.
    run_number: Mapped[int | None] = mapped_column(Integer)
    signed_state: Mapped[str | None] = mapped_column(String(64))
    at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)


class SecondOpinion(Base):
    """Every registered detector run on every frame that saw a finding or a region.

    target: {"finding_id"} or {"rivet_id"} or {"center": [x, y, z], "radius_m"}, world frame, metres."""

    __tablename__ = "second_opinions"

    id: Mapped[int] = mapped_column(primary_key=True)
    flight_id: Mapped[int] = mapped_column(ForeignKey("flights.id", ondelete="CASCADE"), index=True)
    finding_id: Mapped[int | None] = mapped_column(ForeignKey("findings.id", ondelete="CASCADE"), index=True)
    target: Mapped[dict[str, Any]] = mapped_column(JSON)
    requested_by: Mapped[str] = mapped_column(String(80))
    summary: Mapped[str] = mapped_column(Text)
    at: Mapped[datetime] = mapped_column(UtcDateTime(), default=utcnow)

    verdicts: Mapped[list[SecondOpinionVerdict]] = relationship(
        back_populates="opinion", cascade="all, delete-orphan", order_by="SecondOpinionVerdict.id"
    )


class SecondOpinionVerdict(Base):
    """One detector's verdict on one frame: did it flag the target, how sure, and the crop it saw (JPEG)."""

    __tablename__ = "second_opinion_verdicts"

    id: Mapped[int] = mapped_column(primary_key=True)
    opinion_id: Mapped[int] = mapped_column(ForeignKey("second_opinions.id", ondelete="CASCADE"), index=True)
    detector: Mapped[str] = mapped_column(String(80))
    params: Mapped[dict[str, Any]] = mapped_column(JSON)
    frame_index: Mapped[int] = mapped_column(Integer)
    found: Mapped[bool] = mapped_column()
    confidence: Mapped[float | None] = mapped_column(Float)
    evidence: Mapped[dict[str, Any]] = mapped_column(JSON)  # bbox, pixel distance, detections in the crop
    evidence_jpeg: Mapped[bytes] = mapped_column(LargeBinary)

    opinion: Mapped[SecondOpinion] = relationship(back_populates="verdicts")


class Rivet(Base):
    """A rivet the IIW detector found in a processing run: its fused world position (metres, None when no frame
    had depth under it) and how many frames saw it. Its sightings hold the image positions per frame."""

    __tablename__ = "rivets"

    id: Mapped[int] = mapped_column(primary_key=True)
    flight_id: Mapped[int] = mapped_column(ForeignKey("flights.id", ondelete="CASCADE"), index=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("processing_runs.id", ondelete="CASCADE"), index=True)
    x: Mapped[float | None] = mapped_column(Float)
    y: Mapped[float | None] = mapped_column(Float)
    z: Mapped[float | None] = mapped_column(Float)
    observation_count: Mapped[int] = mapped_column(Integer)

    sightings: Mapped[list[RivetSighting]] = relationship(
        back_populates="rivet", cascade="all, delete-orphan", order_by="RivetSighting.id"
    )


class RivetSighting(Base):
    """One rivet in one frame: centre (u, v) and radius in pixels, and its world position from that frame."""

    __tablename__ = "rivet_sightings"

    id: Mapped[int] = mapped_column(primary_key=True)
    rivet_id: Mapped[int] = mapped_column(ForeignKey("rivets.id", ondelete="CASCADE"), index=True)
    frame_id: Mapped[int] = mapped_column(ForeignKey("frames.id", ondelete="CASCADE"), index=True)
    u: Mapped[float] = mapped_column(Float)
    v: Mapped[float] = mapped_column(Float)
    radius_px: Mapped[float] = mapped_column(Float)
    x: Mapped[float | None] = mapped_column(Float)
    y: Mapped[float | None] = mapped_column(Float)
    z: Mapped[float | None] = mapped_column(Float)

    rivet: Mapped[Rivet] = relationship(back_populates="sightings")
