"""Live sessions: a vehicle's frames stored one by one into an ordinary flight, and those the session's frame
policy picks processed and committed in frame order.

Storage is incremental and crash-safe. The flight row (status "live") and its run 1 are committed when the session
starts. Every arriving frame is stored: its image files are written first, then its frame row is committed, so the
database always holds whole frames whose files exist; a crash can only leave an image file without a row, which
the next frame of that index overwrites and nothing lists. The frame policy (pipelines.frame_policy, chosen at the
start and kept in the run's provenance) then decides each stored frame in order, exactly as an ingest decides it;
a picked frame is processed (server.live.stages runs several at once) and its detections and the findings it
changed are committed in ONE transaction, frames in order. The session ends "complete" (end message) or "failed"
(the vehicle vanished, or processing failed); a flight left "live" by a server that stopped is marked "failed"
with its frames kept when the next server starts (`fail_orphaned_sessions`).

What is processed is the stored frame (its images as written), as an ingest does. Findings are fused by the flight
pipeline's incremental mode (pipelines.flight.IncrementalFlight): each processed frame's observations join the
findings so far, so a frame costs the same at the end of a long flight as at its start, and a finding keeps its id
while its observations gather. When the session ends, the whole flight is fused once more as an ingest fuses it
and the findings are brought in line with that (rows reused where their detections overlap), so a completed live
flight has exactly the findings (and rivets) an ingest of the same frames with the same policy gives.
"""

from __future__ import annotations

import logging
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from sqlalchemy import delete, select, update
from sqlalchemy.orm import Session, sessionmaker

from iiw.pipelines.flight import FlightFindings, FlightPipeline, IncrementalFlight, PipelineChoice
from iiw.pipelines.frame_policy import FrameDecision, FrameSelector
from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.fusion.acis import Cluster
from iiw.pipelines.fusion.multiview import FusedCrack
from iiw.pipelines.geometry.structure import TsdfVolume
from iiw.pipelines.processing import FrameResult
from iiw.server.db import transaction
from iiw.server.errors import NotFound
from iiw.server.flights.service import create_flight
from iiw.server.flights.stored import EncodedFrame, write_frame
from iiw.server.frames.storage import FlightStore, load_colour, load_depth
from iiw.server.live.protocol import StorableParts
from iiw.server.live.schemas import LatencySummary
from iiw.server.models import UNREVIEWED, Finding, FindingDetection, Flight, ProcessingRun, utcnow
from iiw.server.models import Frame as FrameRow
from iiw.server.reviews.carry import retire_merged_findings
from iiw.server.rivets.service import store_rivets
from iiw.server.runs.results import detection_rows, finding_columns

LIVE_FORMAT = "live"

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class StoredFrame:
    """A committed live frame on its way to the frame policy: its arrival number (`sequence`), its frame row, the
    frame as stored (its images decoded only if it is processed) and when it arrived (time.monotonic(), s)."""

    sequence: int
    row_id: int
    encoded: EncodedFrame
    arrived_at: float

    @property
    def index(self) -> int:
        return self.encoded.index


@dataclass(frozen=True)
class FrameOutcome:
    """What one processed live frame gave: its index, its detection count, the flight's findings now and its
    latency (seconds from the frame's arrival to the commit of its findings)."""

    index: int
    detections: int
    findings: list[dict]
    latency_s: float


@dataclass
class LiveSession:
    """One vehicle's open session.

    Its stages run in different threads, each in frame order: `store` (every frame), `decide` (the frame policy),
    `process` (picked frames, several at once) and `commit` (picked frames' results, in frame order). `decide`
    for frame k needs `commit` done for every picked frame up to `observe_due(k)` (the policy's lag), which
    server.live.stages sees to. A frame that fails to store or commit ends the session (the router marks it
    failed), so the in-memory state never has to be rolled back."""

    factory: sessionmaker[Session]
    flight_id: int
    run_id: int
    camera: CameraModel
    pipeline: FlightPipeline
    files: FlightStore  # the flight's artefact folder
    flight: IncrementalFlight  # the pipeline's incremental mode
    selector: FrameSelector  # the session's frame policy
    next_index: int = 0
    processed_frame_ids: list[int] = field(default_factory=list)  # the row of each processed frame, in order
    processed_indices: list[int] = field(default_factory=list)  # and its index
    detection_ids: list[int] = field(default_factory=list)  # the detection row of each of fusion's observations
    finding_ids: dict[int, int] = field(default_factory=dict)  # fusion key -> finding row id
    links: dict[int, set[int]] = field(default_factory=dict)  # finding row id -> its detection row ids
    summaries: dict[int, dict] = field(default_factory=dict)  # finding row id -> what `processed` says of it
    skipped: int = 0  # frames the policy skipped
    dropped: int = 0  # stored frames that found the queue full and were never decided
    latencies_s: list[float] = field(default_factory=list)  # of each processed frame, in order
    # decide (one thread) and commit's observe (another) both touch the selector.
    _selector_lock: threading.Lock = field(default_factory=threading.Lock)

    def store(
        self, frame: Frame, *, sequence: int, arrived_at: float, parts: StorableParts | None = None
    ) -> StoredFrame:
        """Store `frame` as the flight's next frame (files, then its row, committed). parts: the frame's images as
        received, stored as they are where already in stored form."""
        index = self.next_index
        parts = parts or StorableParts(None, None)
        # The message's depth PNG holds exactly frame.depth (it was decoded from it), so it is written as it came.
        encoded = write_frame(self.files, frame, index=index, colour_jpeg=parts.colour_jpeg, exact_depth=parts.depth)
        images = encoded.images
        with transaction(self.factory) as session:
            row = FrameRow(
                flight_id=self.flight_id,
                index=index,
                timestamp=frame.timestamp,
                body_to_world=frame.body_to_world.tolist(),
                colour_path=images.colour_path,
                depth_path=images.depth_path,
                right_path=images.right_path,
            )
            session.add(row)
            session.flush()
            session.execute(
                update(Flight).where(Flight.id == self.flight_id).values(frame_count=index + 1, last_frame_at=utcnow())
            )
            session.execute(update(ProcessingRun).where(ProcessingRun.id == self.run_id).values(frame_count=index + 1))
        self.next_index = index + 1
        return StoredFrame(sequence=sequence, row_id=row.id, encoded=encoded, arrived_at=arrived_at)

    def observe_due(self, index: int) -> int:
        """The highest frame index whose picked frames must be committed before frame `index` is decided."""
        return self.selector.observe_due(index)

    def decide(self, stored: StoredFrame) -> FrameDecision:
        """The frame policy's decision on the next stored frame (frames in index order)."""
        with self._selector_lock:
            decision = self.selector.decide(stored.encoded.posed())
        if not decision.process:
            self.skipped += 1
        return decision

    def process(self, stored: StoredFrame) -> FrameResult:
        """A picked frame, its stored images decoded, through the pipeline (thread-safe: frames may be processed at
        once)."""
        return self.pipeline.process(stored.encoded.decoded(), camera=self.camera)

    def commit(self, stored: StoredFrame, result: FrameResult) -> FrameOutcome:
        """Fuse `result` (of the flight's next picked frame) into the findings and commit its detections and the
        findings it changed in one transaction; then tell the frame policy what the frame found."""
        fused = self.flight.add_result(result)
        with transaction(self.factory) as session:
            rows = detection_rows(result, pipeline=self.pipeline)
            for detection in rows:
                detection.frame_id, detection.run_id = stored.row_id, self.run_id
            session.add_all(rows)
            session.flush()
            self.detection_ids += [rows[number].id for number in fused.fused]
            written = self._write_findings(
                session,
                [(self.finding_ids.get(key), finding) for key, finding in fused.changed.items()],
                gone=[self.finding_ids.pop(key) for key in fused.removed if key in self.finding_ids],
            )
            self.finding_ids.update(zip(fused.changed, written, strict=False))
            session.execute(
                update(ProcessingRun).where(ProcessingRun.id == self.run_id).values(frames_done=self.decided)
            )
        with self._selector_lock:
            self.selector.observe(stored.encoded.posed(), result)
        self.processed_frame_ids.append(stored.row_id)
        self.processed_indices.append(stored.index)
        latency = time.monotonic() - stored.arrived_at
        self.latencies_s.append(latency)
        logger.debug(
            "live flight %d: frame %d committed %.0f ms after it arrived",
            self.flight_id,
            stored.index,
            latency * 1000.0,
        )
        return FrameOutcome(
            index=stored.index,
            detections=len(rows),
            findings=[s for _, s in sorted(self.summaries.items())],
            latency_s=latency,
        )

    def add_frame(self, frame: Frame, *, parts: StorableParts | None = None) -> FrameOutcome | FrameDecision:
        """The stages one after another for one frame: store it, decide it and, if picked, process and commit it.
        Returns the outcome, or the policy's decision to skip it."""
        stored = self.store(frame, sequence=self.next_index, arrived_at=time.monotonic(), parts=parts)
        decision = self.decide(stored)
        if not decision.process:
            return decision
        return self.commit(stored, self.process(stored))

    @property
    def processed(self) -> int:
        return len(self.processed_frame_ids)

    @property
    def decided(self) -> int:
        """Frames the policy has decided, processed or not (the run's frames_done)."""
        return self.processed + self.skipped

    def latency_summary(self) -> LatencySummary:
        return LatencySummary.of(self.latencies_s)

    def _write_findings(
        self,
        session: Session,
        changes: list[tuple[int | None, FusedCrack | Cluster]],
        *,
        gone: list[int],
        settled: FlightFindings | None = None,
    ) -> list[int]:
        """Create or update one finding row per (row id or None, fused finding) and retire the rows `gone`;
        a kept row keeps its review. Returns the changes' row ids. settled: the whole flight's fusion the findings
        come from, with their evidence (frame by frame there is none yet)."""
        retire_merged_findings(session, gone)  # a reviewed one is archived with its history, never deleted
        # One query for the rows to update and one flush for the new ones, however many findings changed.
        kept = [finding_id for finding_id, _ in changes if finding_id is not None]
        existing = {f.id: f for f in session.scalars(select(Finding).where(Finding.id.in_(kept)))} if kept else {}
        written = []
        for finding_id, fused in changes:
            finding = (
                existing[finding_id]
                if finding_id is not None
                else Finding(flight_id=self.flight_id, run_id=self.run_id, status=UNREVIEWED)
            )
            assessment = None if settled is None else settled.assessment_of(fused)
            for name, value in finding_columns(fused, assessment).items():
                setattr(finding, name, value)
            session.add(finding)
            written.append((finding, fused))
        session.flush()
        ids = []
        for finding, fused in written:
            wanted = {self.detection_ids[m] for m in fused.members}
            linked = self.links.get(finding.id, set())
            if linked - wanted:
                session.execute(
                    delete(FindingDetection).where(
                        FindingDetection.finding_id == finding.id, FindingDetection.detection_id.in_(linked - wanted)
                    )
                )
            session.add_all(FindingDetection(finding_id=finding.id, detection_id=d) for d in sorted(wanted - linked))
            self.links[finding.id] = wanted
            self.summaries[finding.id] = finding_summary(finding)
            ids.append(finding.id)
        for finding_id in gone:
            self.links.pop(finding_id, None)
            self.summaries.pop(finding_id, None)
        session.flush()
        return ids

    def _settle_findings(self) -> None:
        """Fuse the whole flight as an ingest does and make the findings that: a row whose observations are
        exactly a batch finding's keeps them (and gets the evidence and confidence only the whole flight gives);
        the others take the batch finding they share most with. The rivets, which only the whole flight's fusion
        gives, are stored too."""
        rows = {self.finding_ids[f.members[0]]: set(f.members) for f in self.flight.findings}
        settled = self.flight.settle()
        unmatched = []
        changes: list[tuple[int | None, FusedCrack | Cluster]] = []
        for finding in settled.findings:
            same = next((row for row, members in rows.items() if members == set(finding.members)), None)
            if same is None:
                unmatched.append(finding)
            else:
                changes.append((same, finding))
                del rows[same]
        for finding in unmatched:
            overlap, row = max(
                ((len(members & set(finding.members)), row) for row, members in rows.items()), default=(0, None)
            )
            if not overlap:
                row = None
            changes.append((row, finding))
            if row is not None:
                del rows[row]
        with transaction(self.factory) as session:
            if changes or rows:
                self._write_findings(session, changes, gone=list(rows), settled=settled)
            store_rivets(
                session,
                run=session.get_one(ProcessingRun, self.run_id),
                rivets=settled.rivets,
                frame_ids=self.processed_frame_ids,
                results=self.flight.results,
            )

    def finish(self) -> None:
        """Settle the findings and mark the flight complete (it needs at least one frame) with its structure
        model saved."""
        self._settle_findings()
        self.save_structure()
        self._close(
            "complete" if self.next_index else "failed",
            detail=None if self.next_index else "the live session ended before any frame arrived",
        )

    def fail(self, reason: str) -> None:
        """Mark the flight failed, keeping the frames committed so far."""
        self.save_structure()
        self._close("failed", detail=reason)

    def save_structure(self) -> None:
        """Fuse the processed frames' depth into the structure model (as an ingest does), once the session ends:
        accumulating it per frame would cost each live frame time that grows with the flight."""
        structure = TsdfVolume()
        with self.factory() as session:
            rows = session.scalars(
                select(FrameRow).where(FrameRow.id.in_(self.processed_frame_ids)).order_by(FrameRow.index)
            ).all()
            for row in rows:
                if row.depth_path is None:
                    continue
                depth = load_depth(self.files.data_dir, row.depth_path)
                colour = load_colour(self.files.data_dir, row.colour_path)
                pose = np.asarray(row.body_to_world, dtype=np.float64) @ self.camera.camera_to_body
                structure.add(depth, colour, camera=self.camera, camera_to_world=pose)
        self.files.save_structure(structure.points(), structure.colours())

    def _close(self, status: str, *, detail: str | None) -> None:
        with transaction(self.factory) as session:
            flight = session.get_one(Flight, self.flight_id)
            run = session.get_one(ProcessingRun, self.run_id)
            flight.status = run.status = status
            flight.status_detail = detail
            run.error = detail if status == "failed" else None
            run.frames_done = self.decided
            # As an ingest records it: which frames the policy had processed.
            run.pipeline = {
                **run.pipeline,
                "frame_policy": {**run.pipeline["frame_policy"], "processed_frames": list(self.processed_indices)},
            }
            flight.dropped_frames = self.dropped
            flight.completed_at = run.completed_at = utcnow()
        latency = self.latency_summary()
        logger.info(
            "live flight %d %s: %d frames stored, %d processed, %d skipped by the frame policy, %d dropped; "
            "latency median %s ms, p95 %s ms",
            self.flight_id,
            status,
            self.next_index,
            self.processed,
            self.skipped,
            self.dropped,
            latency.median_ms,
            latency.p95_ms,
        )


def finding_summary(finding: Finding) -> dict:
    return {
        "id": finding.id,
        "kind": finding.kind,
        "position": [finding.x, finding.y, finding.z],
        "length_mm": finding.length_mm,
        "confidence": finding.confidence,
        "observations": finding.observation_count,
    }


def start_session(
    factory: sessionmaker[Session],
    *,
    data_dir: Path,
    name: str,
    structure: dict[str, str],
    camera: CameraModel,
    choice: PipelineChoice,
) -> LiveSession:
    """Create and commit the live flight with its run 1; the vehicle's frames then go through LiveSession's
    stages, the frame policy of `choice` (kept in the run's provenance) choosing those processed."""
    pipeline = choice.resolve()
    incremental = pipeline.incremental()  # refuses a pipeline that cannot fuse frame by frame, before any flight
    folder = uuid.uuid4().hex
    files = FlightStore(data_dir, f"flights/{folder}")
    with transaction(factory) as session:
        flight, run = create_flight(
            session,
            name=name,
            structure=structure,
            camera=camera,
            pipeline=pipeline,
            source_path=f"live:{name}",
            source_format=LIVE_FORMAT,
            status="live",
            artefact_dir=f"flights/{folder}",
            frame_count=0,
        )
        session.flush()
        flight_id, run_id = flight.id, run.id
    files.root.mkdir(parents=True, exist_ok=True)
    return LiveSession(
        factory=factory,
        flight_id=flight_id,
        run_id=run_id,
        camera=camera,
        pipeline=pipeline,
        files=files,
        flight=incremental,
        selector=FrameSelector(pipeline.frame_policy, camera=camera),
    )


def fail_orphaned_sessions(factory: sessionmaker[Session]) -> int:
    """Mark failed every flight still 'live' (its server stopped mid-session); returns how many. Frames are kept."""
    with transaction(factory) as session:
        orphans = session.scalars(select(Flight).where(Flight.status == "live")).all()
        for flight in orphans:
            flight.status = "failed"
            flight.status_detail = (
                f"the server stopped during the live session; the {flight.frame_count} frame(s) "
                "committed before are kept"
            )
            flight.completed_at = utcnow()
        if orphans:
            session.execute(
                update(ProcessingRun)
                .where(ProcessingRun.flight_id.in_([f.id for f in orphans]), ProcessingRun.status == "running")
                .values(status="failed", error="the server stopped during the live session")
            )
        return len(orphans)


def live_flight(session: Session, flight_id: int) -> Flight:
    flight = session.get(Flight, flight_id)
    if flight is None or flight.source_format != LIVE_FORMAT:
        raise NotFound(f"no live session flight {flight_id}")
    return flight
