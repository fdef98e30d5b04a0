"""Tasks handed to a process pool a few at a time, urgent ones first.

A ProcessPoolExecutor runs its tasks in the order they were submitted. Ingest submits frames to store well ahead of
the one being decided, so a picked frame's processing, on whose result the next decisions wait, would queue behind
all of them. Dispatch keeps at most as many tasks in the pool as it has workers and holds the rest itself, so an
urgent task starts as soon as a worker finishes what it is doing.
"""

from __future__ import annotations

import functools
import threading
from collections import deque
from concurrent.futures import CancelledError, Future, ProcessPoolExecutor
from typing import Any


class Dispatch:
    """Submits tasks to `pool`, at most `in_pool` at a time, urgent ones before the others, each kind in order.

    Futures it returns are its own: they take the result (or the exception) of the pool's. After close() nothing
    more is handed to the pool and the tasks still held are cancelled.
    """

    def __init__(self, pool: ProcessPoolExecutor, *, in_pool: int):
        self._pool = pool
        self._in_pool = in_pool
        self._lock = threading.Lock()
        self._urgent: deque[tuple[Any, Any, Future]] = deque()
        self._later: deque[tuple[Any, Any, Future]] = deque()
        self._running = 0
        self._closed = False

    def submit(self, task: Any, argument: Any, *, urgent: bool = False) -> Future:
        """task(argument) in a worker; its Future."""
        mine: Future = Future()
        with self._lock:
            if self._closed:
                raise RuntimeError("the ingest's workers have been shut down")
            (self._urgent if urgent else self._later).append((task, argument, mine))
        self._pump()
        return mine

    def close(self) -> None:
        with self._lock:
            self._closed = True
            held = [*self._urgent, *self._later]
            self._urgent.clear()
            self._later.clear()
        for _task, _argument, mine in held:
            mine.cancel()

    def _pump(self) -> None:
        # Submitted outside the lock: a task the pool has already finished calls _finished at once, in this thread.
        starting = []
        with self._lock:
            while not self._closed and self._running < self._in_pool and (self._urgent or self._later):
                starting.append((self._urgent or self._later).popleft())
                self._running += 1
        for task, argument, mine in starting:
            if not mine.set_running_or_notify_cancel():
                self._finished(None)
                continue
            try:
                inner = self._pool.submit(task, argument)
            except BaseException as error:  # a broken or shut-down pool: the task fails, and says why
                mine.set_exception(error)
                self._finished(None)
                continue
            inner.add_done_callback(functools.partial(self._finished, mine=mine))

    def _finished(self, inner: Future | None, *, mine: Future | None = None) -> None:
        with self._lock:
            self._running -= 1
        if inner is not None and mine is not None:
            error = CancelledError("the ingest's workers were shut down") if inner.cancelled() else inner.exception()
            if error is not None:
                mine.set_exception(error)
            else:
                mine.set_result(inner.result())
        self._pump()
