"""A live session's worker processes: picked frames processed on every core, outside the server's GIL.

Spawned (so the server's threads, event loop and database connections never cross into them), each worker
receives the session's pipeline and camera once and warms them up on a blank frame before the session starts,
so the first real frames pay for neither the imports nor the first call of each routine. A task is a stored frame
(server.flights.stored.EncodedFrame: JPEG bytes and millimetre depth, about 1 MB); its FrameResult comes back.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import Future, ProcessPoolExecutor, wait

import numpy as np

from iiw.pipelines.flight import FlightPipeline
from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.processing import FrameResult
from iiw.server.flights.stored import EncodedFrame
from iiw.server.parent_watch import exit_with_parent

_session: tuple[FlightPipeline, CameraModel] | None = None


def warm_up(pipeline: FlightPipeline, camera: CameraModel) -> None:
    """One blank frame through the pipeline, so that the first real one does not pay for warming it up."""
    blank = Frame(
        index=0,
        timestamp=0.0,
        colour=np.zeros((camera.height, camera.width, 3), np.uint8),
        depth=np.zeros((camera.height, camera.width), np.float32),
        body_to_world=np.eye(4),
    )
    pipeline.process(blank, camera=camera)


def _start(pipeline: FlightPipeline, camera: CameraModel, console: int) -> None:
    """console: the console's pid (server.parent_watch): a worker of a killed console ends with it."""
    global _session
    exit_with_parent(console)
    _session = (pipeline, camera)
    warm_up(pipeline, camera)


def _ready() -> None:
    """A task that returns once its worker has started (and warmed up)."""


def _process(encoded: EncodedFrame) -> FrameResult:
    assert _session is not None
    pipeline, camera = _session
    return pipeline.process(encoded.decoded(), camera=camera)


class FrameProcesses:
    """`workers` processes that process a session's stored frames. Started (and warmed up) when made."""

    def __init__(self, pipeline: FlightPipeline, camera: CameraModel, *, workers: int):
        self._pool = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_start,
            initargs=(pipeline, camera, os.getpid()),
        )
        # The pool starts a process for each task that finds none idle: `workers` tasks start them all.
        wait([self._pool.submit(_ready) for _ in range(workers)])

    def process(self, encoded: EncodedFrame) -> Future[FrameResult]:
        return self._pool.submit(_process, encoded)

    def shutdown(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
