"""Dispatch hands a process pool a few tasks at a time, urgent ones first: a picked frame's processing does not
queue behind the frames stored ahead of it."""

from __future__ import annotations

import multiprocessing
import time
from concurrent.futures import CancelledError, ProcessPoolExecutor

import pytest

from iiw.server.flights.dispatch import Dispatch


def stamped(seconds: float) -> tuple[float, float]:
    """Sleep `seconds` in a worker; when it started and ended (time.time)."""
    started = time.time()
    time.sleep(seconds)
    return started, time.time()


def failing(message: str) -> None:
    raise ValueError(message)


@pytest.fixture
def pool():
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as executor:
        executor.submit(int, 0).result()  # the worker started before any timing
        yield executor


def test_an_urgent_task_runs_before_the_ones_held_back_and_the_pool_holds_one_at_a_time(pool):
    dispatch = Dispatch(pool, in_pool=1)
    later = [dispatch.submit(stamped, 0.2) for _ in range(4)]
    urgent = dispatch.submit(stamped, 0.0, urgent=True)
    spans = [future.result(timeout=30) for future in later]
    urgent_start, _ = urgent.result(timeout=30)
    # The first of the later ones was already in the pool; the urgent one comes next, before the other three.
    assert spans[0][1] <= urgent_start < spans[1][0]
    # One worker, one task in the pool: each later task starts after the one before it ended, in order.
    assert all(a[1] <= b[0] for a, b in zip(spans, spans[1:], strict=False))


def test_a_failing_task_fails_its_future_and_the_rest_still_run(pool):
    dispatch = Dispatch(pool, in_pool=1)
    bad = dispatch.submit(failing, "frame 7 is corrupt")
    good = dispatch.submit(stamped, 0.0)
    with pytest.raises(ValueError, match="frame 7 is corrupt"):
        bad.result(timeout=30)
    assert good.result(timeout=30)


def test_closing_cancels_what_it_still_holds_and_takes_no_more(pool):
    dispatch = Dispatch(pool, in_pool=1)
    running = dispatch.submit(stamped, 0.5)
    held = dispatch.submit(stamped, 0.0)
    dispatch.close()
    assert held.cancelled()
    assert running.result(timeout=30)  # what the pool had is finished
    with pytest.raises(RuntimeError, match="shut down"):
        dispatch.submit(stamped, 0.0)
    with pytest.raises(CancelledError):
        held.result()
