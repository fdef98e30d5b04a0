"""Frame executors: process a run's stored frames with its pipeline and hand the FrameResults back in frame order.

`InProcessExecutor` processes them here, one by one. `DaskExecutor` fans them out in chunks to the workers of a
Dask distributed cluster (IIW_EXECUTOR=dask://HOST:8786): each worker reads its frames from shared storage
(IIW_FRAMES_URL) and runs the flight pipeline's chunked mode (FlightPipeline.process_chunk); the
coordinator (the console or `iiw process`) gathers the results, fuses them (FlightPipeline.fuse) and writes them
to the shared database, so workers never touch the database. Both run the same per-frame step on the same stored frames, so they find the same.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from iiw.pipelines.flight import FlightPipeline
from iiw.pipelines.frames import CameraModel
from iiw.pipelines.processing import FrameResult
from iiw.server.config import Settings
from iiw.server.errors import BadInput
from iiw.server.executor.storage import FrameStorage, StoredFrame

DEFAULT_CHUNK_FRAMES = 4


class FrameExecutor(Protocol):
    def process(
        self, frames: Sequence[StoredFrame], *, pipeline: FlightPipeline, camera: CameraModel
    ) -> Iterator[FrameResult]:
        """Each frame's result, in the order of `frames`, as soon as it and those before it are done."""


@dataclass
class InProcessExecutor:
    storage: FrameStorage

    def process(
        self, frames: Sequence[StoredFrame], *, pipeline: FlightPipeline, camera: CameraModel
    ) -> Iterator[FrameResult]:
        for frame in frames:
            yield pipeline.process(self.storage.load(frame), camera=camera)


@dataclass
class DaskExecutor:
    """Chunks of `chunk_frames` frames, one Dask task each. `client`: a distributed.Client; without one, each
    process() connects to the scheduler at `address` and disconnects when done."""

    storage: FrameStorage
    address: str | None = None
    client: Any = None
    chunk_frames: int = DEFAULT_CHUNK_FRAMES

    def process(
        self, frames: Sequence[StoredFrame], *, pipeline: FlightPipeline, camera: CameraModel
    ) -> Iterator[FrameResult]:
        client = self.client or _connect(self.address)
        chunks = [tuple(frames[i : i + self.chunk_frames]) for i in range(0, len(frames), self.chunk_frames)]
        futures = [
            client.submit(process_chunk, chunk, pipeline=pipeline, camera=camera, storage=self.storage, pure=False)
            for chunk in chunks
        ]
        try:
            for future in futures:
                yield from future.result()
        finally:
            client.cancel(futures)
            if client is not self.client:
                client.close()


def _connect(address: str | None):
    from distributed import Client

    try:
        return Client(address, timeout="20s")
    except OSError as error:
        raise BadInput(f"cannot reach the Dask scheduler at {address}: {error}") from None


def process_chunk(
    frames: Sequence[StoredFrame], *, pipeline: FlightPipeline, camera: CameraModel, storage: FrameStorage
) -> list[FrameResult]:
    """The task a Dask worker runs: load each frame from shared storage and process it (no database, no writes).
    The pipeline travels pickled (registry entries by name, parameters as validated models)."""
    return pipeline.process_chunk((storage.load(frame) for frame in frames), camera=camera)


def executor_for(settings: Settings) -> InProcessExecutor | DaskExecutor:
    """The executor IIW_EXECUTOR names, reading frames from IIW_FRAMES_URL (default: the data dir)."""
    storage = FrameStorage(settings.frames_url or str(settings.data_dir))
    if settings.executor == "inprocess":
        return InProcessExecutor(storage)
    return DaskExecutor(storage, address=settings.executor.removeprefix("dask://"))
