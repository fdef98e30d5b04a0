"""The stages a live session's frames go through, each in frame order and all at once (docs/live-protocol.md):

    receive (router) -> arrivals -> store -> waiting -> decide -> processing (workers) -> commit -> answer

- store: every frame is decoded, checked and stored (LiveSession.store); a malformed one is rejected. The router
  reads no further message while ARRIVALS_READ_AHEAD frames wait to be stored, so a vehicle that sends faster
  than frames can be stored is slowed by the WebSocket's flow control; nothing is lost there.
- decide: the frame policy decides each stored frame in order; a skipped frame is answered at once. Deciding
  frame k first waits until every picked frame up to the policy's `observe_due(k)` is committed, so the live
  decisions are exactly an ingest's. A stored frame that finds `waiting` full (IIW_LIVE_QUEUE_FRAMES) is
  dropped: kept in the flight but never decided nor processed, counted, and reported to the vehicle at once.
- processing: up to `workers` picked frames go through the pipeline at the same time, in worker processes
  (server.live.workers), so a run of picked frames is not processed strictly one after another and the
  processing does not compete for the server's GIL; `workers=0` processes them one at a time in a thread here.
- commit: the results are fused and committed in frame order and answered with the flight's findings; the
  flight's 3D scene, if open, is brought up to date in the background (refreshes coalesce).

Latency, measured per processed frame, runs from the frame's arrival (the router's read of the message) to the
commit of its findings.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections import deque
from collections.abc import Awaitable, Callable
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

from starlette.concurrency import run_in_threadpool

from iiw.pipelines.errors import PipelineError
from iiw.pipelines.processing import FrameResult
from iiw.server.errors import BadInput, DomainError
from iiw.server.live.protocol import decode_message
from iiw.server.live.service import LiveSession, StoredFrame
from iiw.server.live.workers import FrameProcesses, warm_up

# Frames read from the WebSocket before they are stored: a small cushion for a slow disk or commit.
ARRIVALS_READ_AHEAD = 8

logger = logging.getLogger(__name__)

_END = object()


@dataclass(frozen=True)
class Arrival:
    """A frame message as read: its arrival number, its bytes and when it was read (time.monotonic(), s)."""

    sequence: int
    data: bytes
    arrived_at: float


class _StageFailure(Exception):
    """Ends the session: a frame could not be stored, processed or committed (the message says which and why)."""


class FrameStages:
    """The stages of one live session. `await open()` (which starts and warms up the processing, seconds), then
    `arrive()` each frame message in order, then `close()`, which waits until every frame that arrived has gone
    through and returns why the session failed (or None). `failure` is set as soon as a stage fails; the stages
    then stop and the router stops reading."""

    def __init__(
        self,
        session: LiveSession,
        send: Callable[[dict], Awaitable[None]],
        *,
        queue_frames: int,
        workers: int,
        refresh_scene: Callable[[], None],
    ):
        self.session = session
        self.send = send
        self.refresh_scene = refresh_scene
        self.failure: str | None = None
        self.arrivals: asyncio.Queue = asyncio.Queue(maxsize=ARRIVALS_READ_AHEAD)
        self.waiting: asyncio.Queue = asyncio.Queue(maxsize=queue_frames)
        self.picked: asyncio.Queue = asyncio.Queue()  # (StoredFrame, its processing), at most `workers`
        self.workers = workers
        self.slots = asyncio.Semaphore(max(workers, 1))
        self.uncommitted: deque[int] = deque()  # indices of the picked frames not committed yet, in order
        self.committed = asyncio.Condition()
        # One thread for each ordered stage (store, decide, commit), so that close() can wait for the database
        # work of each; a pool for the processing.
        self.storing, self.deciding, self.committing = (ThreadPoolExecutor(1) for _ in range(3))
        self.processes: FrameProcesses | None = None
        self.processing_here = ThreadPoolExecutor(1)  # workers=0
        self.tasks: list[asyncio.Task] = []
        self._refreshing: asyncio.Task | None = None
        self._refresh_again = False

    async def open(self) -> None:
        """Start the processing (worker processes, or a warmed-up pipeline here) and the stages."""
        session = self.session
        if self.workers:
            self.processes = await run_in_threadpool(
                FrameProcesses, session.pipeline, session.camera, workers=self.workers
            )
        else:
            await self._in(self.processing_here, warm_up, session.pipeline, session.camera)
        self.tasks = [asyncio.create_task(self._guarded(stage)) for stage in (self._store, self._decide, self._commit)]

    async def arrive(self, sequence: int, data: bytes) -> None:
        """Hand the stages a frame message, read just now; waits while ARRIVALS_READ_AHEAD frames wait for storing."""
        arrival = Arrival(sequence=sequence, data=data, arrived_at=time.monotonic())
        if self.failure is None:
            await self.arrivals.put(arrival)

    async def close(self) -> str | None:
        """Let every frame that arrived go through (or the stages stop on a failure) and return the failure."""
        if self.failure is None:
            await self.arrivals.put(_END)
        await asyncio.gather(*self.tasks, return_exceptions=True)
        if self.processes is not None:
            self.processes.shutdown()
        self.processing_here.shutdown(wait=False, cancel_futures=True)
        # Stopped stages may still be in a thread's database work: wait for it before the flight is closed.
        for executor in (self.storing, self.deciding, self.committing):
            await run_in_threadpool(executor.shutdown, wait=True)
        if self._refreshing is not None:
            await self._refreshing
        return self.failure

    # ---- the stages -----------------------------------------------------------------------------------------

    async def _store(self) -> None:
        while (arrival := await self.arrivals.get()) is not _END:
            try:
                stored = await self._in(self.storing, self._decode_and_store, arrival)
            except BadInput as error:
                # A malformed frame is refused and reported; the session goes on with the next one.
                await self.send({"type": "rejected", "sequence": arrival.sequence, "message": str(error)})
                continue
            except (DomainError, PipelineError, OSError) as error:
                raise _StageFailure(f"frame {arrival.sequence} could not be stored: {error}") from None
            try:
                self.waiting.put_nowait(stored)
            except asyncio.QueueFull:
                self.session.dropped += 1
                await self.send(
                    {
                        "type": "dropped",
                        "sequence": stored.sequence,
                        "index": stored.index,
                        "dropped": self.session.dropped,
                        "message": f"{self.waiting.maxsize} frames wait for the frame policy "
                        "(IIW_LIVE_QUEUE_FRAMES): this one is stored but will not be processed; a sparser frame "
                        "policy or fewer frames a second keeps up",
                    }
                )
        await self.waiting.put(_END)

    def _decode_and_store(self, arrival: Arrival) -> StoredFrame:
        frame, parts = decode_message(arrival.data, camera=self.session.camera, index=self.session.next_index)
        return self.session.store(frame, sequence=arrival.sequence, arrived_at=arrival.arrived_at, parts=parts)

    async def _decide(self) -> None:
        while (stored := await self.waiting.get()) is not _END:
            due = self.session.observe_due(stored.index)

            def observed(due: int = due) -> bool:
                return not self.uncommitted or self.uncommitted[0] > due

            async with self.committed:
                await self.committed.wait_for(observed)
            decision = await self._in(self.deciding, self.session.decide, stored)
            if not decision.process:
                await self.send(
                    {"type": "skipped", "sequence": stored.sequence, "index": stored.index, "reason": decision.reason}
                )
                continue
            await self.slots.acquire()
            self.uncommitted.append(stored.index)
            await self.picked.put((stored, asyncio.wrap_future(self._processing(stored))))
        await self.picked.put(_END)

    async def _commit(self) -> None:
        while (item := await self.picked.get()) is not _END:
            stored, processing = item
            try:
                outcome = await self._in(self.committing, self.session.commit, stored, await processing)
            except (DomainError, PipelineError, OSError) as error:
                raise _StageFailure(f"frame {stored.sequence} could not be processed: {error}") from None
            self.slots.release()
            async with self.committed:
                self.uncommitted.popleft()
                self.committed.notify_all()
            await self.send(
                {
                    "type": "processed",
                    "sequence": stored.sequence,
                    "index": outcome.index,
                    "detections": outcome.detections,
                    "findings": outcome.findings,
                    "server_ms": round(outcome.latency_s * 1000.0, 1),
                }
            )
            self._refresh_soon()

    # ---- plumbing -------------------------------------------------------------------------------------------

    def _processing(self, stored: StoredFrame) -> Future[FrameResult]:
        if self.processes is not None:
            return self.processes.process(stored.encoded)
        return self.processing_here.submit(self.session.process, stored)

    async def _in(self, executor: Executor, function: Callable[..., Any], *args: Any) -> Any:
        return await asyncio.get_running_loop().run_in_executor(executor, function, *args)

    async def _guarded(self, stage: Callable[[], Awaitable[None]]) -> None:
        """Run a stage; on its failure record why, stop the other stages and free the router."""
        try:
            await stage()
        except asyncio.CancelledError:
            if self.failure is None:
                raise
        except _StageFailure as error:
            self._fail(str(error))
        except Exception as error:  # a bug or a database outage: the flight is failed, not left live
            logger.exception("live flight %d: a stage failed", self.session.flight_id)
            self._fail(f"the server could not go on with the session ({error.__class__.__name__})")

    def _fail(self, reason: str) -> None:
        if self.failure is not None:
            return
        self.failure = reason
        for task in self.tasks:
            if task is not asyncio.current_task():
                task.cancel()
        while not self.arrivals.empty():  # a router waiting to hand over a frame goes on and sees the failure
            self.arrivals.get_nowait()

    def _refresh_soon(self) -> None:
        """Bring the 3D scene up to date in the background; a refresh asked for during one runs once after it."""
        if self._refreshing is None or self._refreshing.done():
            self._refreshing = asyncio.create_task(self._refresh())
        else:
            self._refresh_again = True

    async def _refresh(self) -> None:
        while True:
            self._refresh_again = False
            try:
                await run_in_threadpool(self.refresh_scene)
            except Exception:  # the scene is a view: the session goes on without it
                logger.exception("live flight %d: the 3D scene could not be refreshed", self.session.flight_id)
            if not self._refresh_again:
                return
