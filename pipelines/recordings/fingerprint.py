"""A recording's content fingerprint, so that ingesting the same recording twice is noticed."""

from __future__ import annotations

import hashlib
from pathlib import Path

from iiw.pipelines.errors import RecordingError

_BLOCK = 1 << 20


def recording_fingerprint(path: str | Path) -> str:
    """'sha256:<hex>' of a file's bytes, or of a folder's files (relative names and bytes, in sorted order).

    Read in 1 MiB blocks, so memory stays flat for any size. Hidden files (names starting with '.') are left
    out, so a copy of a folder with different editor or OS litter still matches.
    """
    root = Path(path)
    digest = hashlib.sha256()
    try:
        if root.is_file():
            files = [root]
        else:
            files = sorted(
                p
                for p in root.rglob("*")
                if p.is_file() and not any(part.startswith(".") for part in p.relative_to(root).parts)
            )
        for file in files:
            if file is not root:
                name = file.relative_to(root).as_posix().encode()
                digest.update(len(name).to_bytes(8, "little") + name)
            digest.update(file.stat().st_size.to_bytes(8, "little"))
            with file.open("rb") as handle:
                while block := handle.read(_BLOCK):
                    digest.update(block)
    except OSError as error:
        raise RecordingError(root, f"cannot be read to fingerprint it ({error.strerror or error})") from error
    return f"sha256:{digest.hexdigest()}"
