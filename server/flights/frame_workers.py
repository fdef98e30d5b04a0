"""Ingest's per-frame work on both cores: storing every frame and processing the picked ones in worker processes.

A pool of worker processes (spawned, so a server's threads and database connections never cross into them) each
receives the camera, the flight's store and the pipeline once, when it starts. The coordinator then hands out
small tasks: store frame i (decode it, write its images; a folder recording's frames are decoded by the workers
themselves, each task carrying its frame's source, a streamed one's by the coordinator, which reads the stream),
and process an EncodedFrame (decode the stored images, detect and locate, and compute the frame's share of the
structure and its surface fit). Processing a picked frame goes to the first worker free, before any frame still to
be stored, since the decisions after it wait for its result. The results come back in frame order, through
Futures; `workers=0` runs the same tasks in this process, one after another, which is what a parallel run must
equal.
"""

from __future__ import annotations

import multiprocessing
import os
from collections import deque
from collections.abc import Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

import cv2

from iiw.pipelines.domain import SurfaceFit, surface_fit
from iiw.pipelines.flight import FlightPipeline
from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.geometry.structure import FrameVoxels, TsdfVolume
from iiw.pipelines.processing import FrameResult
from iiw.pipelines.recordings import Recording
from iiw.pipelines.recordings.types import FrameSource, StreamedRecording
from iiw.server.flights.dispatch import Dispatch
from iiw.server.flights.stored import EncodedFrame, write_frame
from iiw.server.frames.storage import FlightStore
from iiw.server.parent_watch import exit_with_parent

# Below this many frames a pool's start (a few seconds of imports per worker) costs more than it saves.
MIN_PARALLEL_FRAMES = 150
# Frames being stored ahead of the one being decided, per worker: enough to keep the workers busy while the
# coordinator waits for a processed frame's result (about half a second, some 15 frames at 30 frames/s: storing
# one takes a worker 15-25 ms), few enough that memory stays flat (an 848x480 RGB-D frame is about 1 MB here).
# They are handed to the pool a few at a time (server.flights.dispatch), so a picked frame never waits behind them.
STORE_AHEAD_PER_WORKER = 16


@dataclass(frozen=True)
class ProcessedFrame:
    """One processed frame: its FrameResult (without stereo depth), its FrameVoxels for the flight's structure
    and the SurfaceFit of its depth (None without depth) for the domain check."""

    result: FrameResult
    voxels: FrameVoxels
    surface: SurfaceFit | None


@dataclass(frozen=True)
class _Work:
    # Small, so that a worker's start never waits on it: a pipe takes 64 KB at once, and a folder recording's
    # sources (some 350 bytes a frame) go with the tasks that decode them instead.
    camera: CameraModel
    store: FlightStore
    pipeline: FlightPipeline
    structure: TsdfVolume  # empty: its settings give each frame's voxels


_work: _Work | None = None


def _start(work: _Work) -> None:
    global _work
    _work = work


def _start_worker(work: _Work, parent: int) -> None:
    """parent: the ingest's pid (server.parent_watch)."""
    _start(work)
    # One process per core already: OpenCV's own threads would only contend with the other workers.
    cv2.setNumThreads(1)
    exit_with_parent(parent)


def _decodes_by_index(recording: Recording) -> bool:
    """Whether workers can decode the recording's frames apart (a folder's files); anything else (a bag, a video,
    frames built in memory) is read in order by the ingest and its frames handed to the workers."""
    return isinstance(recording, Recording) and not isinstance(recording, StreamedRecording)


def _store_source(task: tuple[int, FrameSource]) -> EncodedFrame:
    """Decode frame `index` of a folder recording from its source, and store it."""
    assert _work is not None
    index, source = task
    exact = source.millimetre_depth(camera=_work.camera)
    frame = source.decode(index, camera=_work.camera, with_depth=exact is None)
    return write_frame(_work.store, frame, index=index, exact_depth=exact)


def _store_frame(frame: Frame) -> EncodedFrame:
    """Store a frame the coordinator decoded from a streamed recording."""
    assert _work is not None
    return write_frame(_work.store, frame, index=frame.index)


def _process(encoded: EncodedFrame) -> ProcessedFrame:
    """Process a stored frame as every later run reads it back."""
    assert _work is not None
    camera = _work.camera
    stored = encoded.decoded()
    result = _work.pipeline.process(stored, camera=camera)
    depth = stored.depth if stored.depth is not None else result.stereo_depth
    if depth is None:
        return ProcessedFrame(result=result, voxels=FrameVoxels.empty(), surface=None)
    voxels = _work.structure.frame_voxels(
        depth, stored.colour, camera=camera, camera_to_world=stored.camera_to_world(camera)
    )
    surface = surface_fit(depth, fx=camera.fx, fy=camera.fy, cx=camera.cx, cy=camera.cy)
    return ProcessedFrame(result=replace(result, stereo_depth=None), voxels=voxels, surface=surface)


class FrameWorkers:
    """The pool (a context manager). workers: processes; 0 does every task here, in order; None picks the CPU
    count for a recording of at least MIN_PARALLEL_FRAMES frames, else 0."""

    def __init__(
        self,
        *,
        recording: Recording,
        store: FlightStore,
        pipeline: FlightPipeline,
        structure: TsdfVolume,
        workers: int | None = None,
    ):
        if workers is None:
            workers = (os.cpu_count() or 1) if recording.frame_count >= MIN_PARALLEL_FRAMES else 0
        self.workers = workers
        self.recording = recording
        self._work = _Work(
            camera=recording.camera,
            store=store,
            pipeline=pipeline,
            structure=TsdfVolume(
                voxel_m=structure.voxel_m, truncation_m=structure.truncation_m, stride=structure.stride
            ),
        )
        self._pool: ProcessPoolExecutor | None = None
        self._dispatch: Dispatch | None = None

    def __enter__(self) -> FrameWorkers:
        if self.workers > 0:
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_start_worker,
                initargs=(self._work, os.getpid()),
            )
            self._dispatch = Dispatch(self._pool, in_pool=self.workers)
        else:
            _start(self._work)
        return self

    def __exit__(self, *_: Any) -> None:
        if self._dispatch is not None:
            self._dispatch.close()
            self._dispatch = None
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def stored(self) -> Iterator[EncodedFrame]:
        """Every frame of the recording stored, in order, a bounded number ahead of the one taken."""
        ahead = max(1, self.workers) * STORE_AHEAD_PER_WORKER
        queued: deque[Future[EncodedFrame]] = deque()
        if not _decodes_by_index(self.recording):
            tasks: Iterator[Future[EncodedFrame]] = (
                self._run(_store_frame, frame) for frame in self.recording.frames()
            )
        else:
            tasks = (self._run(_store_source, task) for task in enumerate(self.recording.sources))
        for task in tasks:
            queued.append(task)
            if len(queued) > ahead:
                yield queued.popleft().result()
        while queued:
            yield queued.popleft().result()

    def process(self, encoded: EncodedFrame) -> Future[ProcessedFrame]:
        """Process a stored frame, ahead of the frames still to be stored: the decisions that follow a picked
        frame wait for its result."""
        return self._run(_process, encoded, urgent=True)

    def _run(self, task: Any, argument: Any, *, urgent: bool = False) -> Future:
        if self._dispatch is not None:
            return self._dispatch.submit(task, argument, urgent=urgent)
        done: Future = Future()
        try:
            done.set_result(task(argument))
        except Exception as error:
            done.set_exception(error)
        return done
