"""Keeping a recording's files inside its folder: every name a manifest or index lists, and every file found in
its folders, must resolve (symbolic links followed) to a path inside the recording root.

The check is made before any file is opened, and its refusal reads the same whether or not the outside path
exists, so a recording cannot be used to read server files or to learn which exist.
"""

from __future__ import annotations

from pathlib import Path, PurePosixPath

from iiw.pipelines.errors import RecordingError


def listed_path(root: Path, name: object, *, listed_in: Path, what: str) -> Path:
    """`root / name` for a relative `name` that a recording's manifest or index file (`listed_in`) lists as
    `what`; RecordingError (on `listed_in`) when it is not a non-empty relative path that stays inside `root`."""
    if not isinstance(name, str) or not name:
        raise RecordingError(listed_in, f"{what} must be a file path inside the recording folder, not {name!r}")
    pure = PurePosixPath(name)
    if pure.is_absolute() or ".." in pure.parts or "\x00" in name or Path(name).is_absolute():
        raise RecordingError(listed_in, f"{what} {name!r} must be a relative path inside the recording folder")
    return within(root, root / pure, listed_in=listed_in, what=f"{what} {name!r}")


def within(root: Path, path: Path, *, listed_in: Path, what: str) -> Path:
    """`path` when it resolves inside `root` (a file found in the recording, or one it names); RecordingError
    otherwise, worded the same whether or not the place it leads to exists."""
    if not path.resolve().is_relative_to(root.resolve()):
        raise RecordingError(listed_in, f"{what} leads outside the recording folder")
    return path
