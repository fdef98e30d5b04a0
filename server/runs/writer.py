"""Writing a long run as it goes: frame and detection rows flushed in batches and let go of, findings at the end.

server.runs.results.store_results writes a run whose results are all in memory; a flight of 10,000 frames would
hold every row (and every detection's mask) until its end. The RunWriter keeps only ids: rows are flushed every
`batch` frames inside the caller's transaction and expunged from the session, so memory stays flat however long
the flight, and the caller's transaction still decides whether any of it is kept.
"""

from __future__ import annotations

from sqlalchemy import insert
from sqlalchemy.orm import Session

from iiw.pipelines.flight import FlightFindings, FlightPipeline
from iiw.pipelines.processing import FrameResult
from iiw.server.flights.stored import EncodedFrame
from iiw.server.models import UNREVIEWED, Finding, FindingDetection, Frame, ProcessingRun
from iiw.server.rivets.service import store_rivets
from iiw.server.runs.results import detection_rows, finding_columns

DEFAULT_BATCH = 64


class RunWriter:
    """Adds a flight's frames and a run's detections, findings and rivets to `session` (inside its transaction).

    add_frame for every frame in order, add_result for each processed one (after its frame), finish once with the
    fusion of the results added.
    """

    def __init__(self, session: Session, *, run: ProcessingRun, pipeline: FlightPipeline, batch: int = DEFAULT_BATCH):
        session.flush()  # the flight and run have their ids
        self.session = session
        self.run_id = run.id
        self.flight_id = run.flight_id
        self.pipeline = pipeline
        self.batch = batch
        self._frame_ids: dict[int, int] = {}  # frame index -> row id, of the frames flushed
        self._unflushed: list[tuple[int, Frame]] = []
        self._result_frames: list[int] = []  # the frame row id of each result added, in order
        self._detection_ids: list[list[int]] = []  # per result added: its detections' row ids, in order

    def add_frame(self, encoded: EncodedFrame) -> None:
        """The flight's next stored frame."""
        images = encoded.images
        row = Frame(
            flight_id=self.flight_id,
            index=encoded.index,
            timestamp=encoded.timestamp,
            body_to_world=encoded.body_to_world.tolist(),
            colour_path=images.colour_path,
            depth_path=images.depth_path,
            right_path=images.right_path,
        )
        self.session.add(row)
        self._unflushed.append((encoded.index, row))
        if len(self._unflushed) >= self.batch:
            self._flush_frames()

    def add_result(self, result: FrameResult) -> None:
        """The next processed frame's result (its frame already added): one detection row per detection."""
        if result.index not in self._frame_ids:
            self._flush_frames()
        frame_id = self._frame_ids[result.index]
        rows = detection_rows(result, pipeline=self.pipeline)
        for row in rows:
            row.frame_id, row.run_id = frame_id, self.run_id
        self.session.add_all(rows)
        self.session.flush()
        self._detection_ids.append([row.id for row in rows])
        self._result_frames.append(frame_id)
        for row in rows:
            self.session.expunge(row)

    def finish(self, *, results: list[FrameResult], fused: FlightFindings) -> None:
        """Write the findings and rivets of `fused` (the pipeline's fusion of `results`, the results added, in
        order; their detections may be left out, the rows hold them)."""
        self._flush_frames()
        for finding in fused.findings:
            row = Finding(
                flight_id=self.flight_id,
                run_id=self.run_id,
                status=UNREVIEWED,
                **finding_columns(finding, fused.assessment_of(finding)),
            )
            self.session.add(row)
            self.session.flush()
            members = [self._detection_ids[frame][number] for frame, number in fused.detections_of(finding)]
            if members:
                self.session.execute(
                    insert(FindingDetection), [{"finding_id": row.id, "detection_id": d} for d in members]
                )
            self.session.expunge(row)
        run = self.session.get_one(ProcessingRun, self.run_id)
        store_rivets(self.session, run=run, rivets=fused.rivets, frame_ids=self._result_frames, results=results)

    def _flush_frames(self) -> None:
        if not self._unflushed:
            return
        self.session.flush()
        for index, row in self._unflushed:
            self._frame_ids[index] = row.id
            self.session.expunge(row)
        self._unflushed = []
