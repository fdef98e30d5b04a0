"""Writing a recording under a hidden name beside its target and renaming it into place once it is complete, so a
failed or interrupted write never leaves a half-written recording under the requested name."""

from __future__ import annotations

import os
import shutil
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from iiw.pipelines.errors import RecordingError


@contextmanager
def staged(out: Path, *, folder: bool) -> Iterator[Path]:
    """A path named like `out` inside a fresh hidden folder beside it, renamed to `out` when the block succeeds;
    the hidden folder goes either way.

    folder: True for a recording folder the writer fills (it is created, and an empty `out` made by the caller
    is replaced); False for a file or a folder the writer creates itself (the path is not created, and `out`
    must not exist). The staged path keeps the final name because rosbags names a bag's files after its folder.
    """
    out = Path(out)
    if folder and out.exists():
        if not out.is_dir():
            raise RecordingError(out, "already exists and is not a folder")
        if any(out.iterdir()):
            raise RecordingError(out, "already exists and is not empty; write the recording to a new folder")
    elif out.exists():
        raise RecordingError(out, "already exists; write the recording to a new path")
    out.parent.mkdir(parents=True, exist_ok=True)
    holder = out.parent / f".{out.name}.partial-{uuid.uuid4().hex}"
    holder.mkdir()
    try:
        staging = holder / out.name
        if folder:
            staging.mkdir()
        yield staging
        # rename(2) replaces an empty folder atomically, so an empty `out` made by the caller is fine.
        os.replace(staging, out)
    finally:
        shutil.rmtree(holder, ignore_errors=True)
