"""Worker processes that end with the process that spawned them.

A pool's worker waits for its next task on a pipe that its siblings also hold open, so it never sees its parent
die: a worker of a SIGKILLed ingest or console would wait for tasks forever, holding its memory.
"""

from __future__ import annotations

import os
import threading
import time

# How often a worker checks that its parent is still alive (seconds).
PARENT_POLL_S = 0.5


def exit_with_parent(parent: int) -> None:
    """Make this worker end itself once `parent` is gone (a daemon thread polls for it). parent: the pid the parent
    gave its workers itself; a worker still starting when its parent is killed would read its new parent (init)
    from os.getppid() and wait for it forever."""
    threading.Thread(target=_watch, args=(parent,), daemon=True).start()


def _watch(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)
