"""Unpacking an uploaded recording archive (zip or tar, optionally gzip/bzip2/xz) safely into a staging folder.

An archive is untrusted: every member is checked before a byte of it is written, and sizes are counted as the data
is actually decompressed (headers can lie). Only regular files and folders with plain relative names are allowed;
anything else (absolute paths, `..`, symbolic or hard links, device files, FIFOs, duplicate names, encrypted zip
members) refuses the whole archive with one message naming the member, and the staging folder is removed.
"""

from __future__ import annotations

import lzma
import re
import shutil
import stat
import tarfile
import zipfile
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import partial
from pathlib import Path, PurePosixPath
from typing import IO

from iiw.server.errors import BadInput, TooLarge

CHUNK = 1 << 20
_DRIVE = re.compile(r"^[A-Za-z]:")


@dataclass(frozen=True)
class ArchiveLimits:
    """How much an archive may unpack to: bytes in all, files and folders, and bytes per packed byte."""

    max_extracted_bytes: int
    max_files: int
    max_ratio: float


@dataclass(frozen=True)
class _Member:
    name: str
    is_dir: bool
    open: Callable[[], IO[bytes]]  # the member's data (regular files only)


def extract_archive(archive: Path, *, into: Path, limits: ArchiveLimits) -> Path:
    """Unpack `archive` into the new folder `into`; returns `into`. BadInput / TooLarge name what was refused, and
    then `into` does not exist."""
    into.mkdir(parents=True)
    try:
        packed = archive.stat().st_size
        budget = min(limits.max_extracted_bytes, int(limits.max_ratio * max(packed, CHUNK)))
        written = 0
        seen: set[PurePosixPath] = set()
        with _members(archive) as members:
            for count, member in enumerate(members, start=1):
                if count > limits.max_files:
                    raise TooLarge(f"the archive holds more than {limits.max_files} files and folders")
                relative = safe_member_path(member.name)
                if relative is None:
                    continue
                if relative in seen:
                    raise BadInput(f"the archive holds {member.name!r} twice")
                seen.add(relative)
                target = into.joinpath(*relative.parts)
                if member.is_dir:
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                with member.open() as source, open(target, "xb") as sink:
                    while chunk := source.read(CHUNK):
                        written += len(chunk)
                        if written > budget:
                            raise TooLarge(_too_much(budget, limits, packed))
                        sink.write(chunk)
    except (FileExistsError, NotADirectoryError, IsADirectoryError) as error:
        shutil.rmtree(into, ignore_errors=True)
        name = Path(error.filename).relative_to(into) if error.filename else "a member"
        raise BadInput(f"the archive member {str(name)!r} clashes with another member of that name") from None
    except (
        tarfile.TarError,
        zipfile.BadZipFile,
        EOFError,
        zlib.error,
        lzma.LZMAError,
        RuntimeError,
        ValueError,
        OSError,
    ) as error:
        shutil.rmtree(into, ignore_errors=True)
        if isinstance(error, OSError) and error.errno is not None:
            raise  # the server's own disk, not the archive
        raise BadInput(f"the archive is damaged ({error.__class__.__name__}: {error})") from None
    except BaseException:
        shutil.rmtree(into, ignore_errors=True)
        raise
    return into


def safe_member_path(name: str) -> PurePosixPath | None:
    """The member's relative path, None for the archive's own root ("./"); BadInput for a name that is absolute,
    climbs out with `..`, uses backslashes or a drive letter, or holds a NUL."""
    if "\x00" in name:
        raise BadInput(f"the archive member {name!r} has a NUL in its name")
    if "\\" in name or _DRIVE.match(name):
        raise BadInput(f"the archive member {name!r} has a Windows path; use forward slashes and relative names")
    if name.startswith("/"):
        raise BadInput(f"the archive member {name!r} has an absolute path; archives may hold only relative paths")
    path = PurePosixPath(name)
    if ".." in path.parts:
        raise BadInput(f"the archive member {name!r} climbs out of the archive with '..'")
    parts = [part for part in path.parts if part != "."]
    return PurePosixPath(*parts) if parts else None


@contextmanager
def _members(archive: Path) -> Iterator[Iterator[_Member]]:
    if zipfile.is_zipfile(archive):
        with zipfile.ZipFile(archive) as zipped:
            yield _zip_members(zipped)
        return
    try:
        tarred = tarfile.open(archive, "r:*")
    except tarfile.TarError:
        raise BadInput("the upload is not a zip or tar archive (.zip, .tar, .tar.gz, .tar.bz2 or .tar.xz)") from None
    with tarred:
        yield _tar_members(tarred)


def _zip_members(packed: zipfile.ZipFile) -> Iterator[_Member]:
    for info in packed.infolist():
        mode = info.external_attr >> 16
        kind = _special_kind(mode) if mode else None
        if kind:
            raise BadInput(
                f"the archive member {info.filename!r} is a {kind}; archives may hold only regular files and folders"
            )
        if info.flag_bits & 0x1:
            raise BadInput(f"the archive member {info.filename!r} is encrypted")
        yield _Member(info.filename, info.is_dir(), partial(packed.open, info))


def _tar_members(packed: tarfile.TarFile) -> Iterator[_Member]:
    # Iterating reads headers one at a time: a bomb of headers stops at max_files without listing them all.
    for info in packed:
        if not (info.isreg() or info.isdir()):
            kind = (
                "symbolic link"
                if info.issym()
                else "hard link"
                if info.islnk()
                else "device file"
                if info.ischr() or info.isblk()
                else "FIFO"
                if info.isfifo()
                else "special file"
            )
            raise BadInput(
                f"the archive member {info.name!r} is a {kind}; archives may hold only regular files and folders"
            )
        yield _Member(info.name, info.isdir(), partial(_tar_file, packed, info))


def _tar_file(packed: tarfile.TarFile, info: tarfile.TarInfo) -> IO[bytes]:
    source = packed.extractfile(info)
    if source is None:  # a regular member always has data; be explicit rather than write an empty file
        raise BadInput(f"the archive member {info.name!r} has no data")
    return source


def _special_kind(mode: int) -> str | None:
    if stat.S_ISLNK(mode):
        return "symbolic link"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "device file"
    if stat.S_ISFIFO(mode):
        return "FIFO"
    if stat.S_ISSOCK(mode):
        return "socket"
    return None


def _too_much(budget: int, limits: ArchiveLimits, packed: int) -> str:
    if budget == limits.max_extracted_bytes:
        return f"the archive unpacks to more than {limits.max_extracted_bytes} bytes (the upload limit)"
    return (
        f"the archive unpacks to more than {limits.max_ratio:g} times its {packed} bytes: refused as a "
        "decompression bomb"
    )
