"""Receiving an uploaded recording archive: counted to the size limit as it arrives, unpacked safely into a staging
folder (server.uploads.archive), opened as a recording and ingested as a new flight.

Layout under the data dir: uploads/<id>.partial/ while the archive arrives and unpacks (swept like an ingest's
partial folders), then uploads/<id>/ holding the unpacked recording, which the flight names as its source. A refused
or failed upload leaves nothing behind.
"""

from __future__ import annotations

import shutil
import uuid
from collections.abc import AsyncIterator
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy.orm import Session, sessionmaker

from iiw.pipelines.errors import RecordingError
from iiw.pipelines.recordings import open_recording
from iiw.pipelines.recordings.fingerprint import recording_fingerprint
from iiw.server.config import Settings
from iiw.server.errors import BadInput
from iiw.server.flights.ingest import ingest_recording, sweep_partial_folders
from iiw.server.images import check_image_files
from iiw.server.recordings.service import check_duplicate
from iiw.server.uploads.archive import ArchiveLimits, extract_archive

ARCHIVE_NAME = "upload.archive"
UNPACKED_NAME = "unpacked"


@dataclass(frozen=True)
class StagedUpload:
    """An upload received in full into its staging folder."""

    staging: Path
    size: int

    @property
    def archive(self) -> Path:
        return self.staging / ARCHIVE_NAME


async def receive(chunks: AsyncIterator[bytes], *, settings: Settings) -> StagedUpload:
    """Write the request body to a new staging folder. Its size is bounded at the edge (server.edge.BodyLimit, with
    IIW_UPLOAD_MAX_BYTES for this route), which stops the stream as soon as it passes the limit; the folder then goes."""
    uploads = settings.data_dir / "uploads"
    sweep_partial_folders(uploads)  # what killed uploads left, once stale
    staging = uploads / f"{uuid.uuid4().hex}.partial"
    staging.mkdir(parents=True)
    size = 0
    try:
        with open(staging / ARCHIVE_NAME, "xb") as sink:
            async for chunk in chunks:
                size += len(chunk)
                sink.write(chunk)
        if size == 0:
            raise BadInput("the upload is empty: send a zip or tar archive of a recording folder as the body")
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return StagedUpload(staging=staging, size=size)


def ingest_upload(
    factory: sessionmaker[Session],
    *,
    upload: StagedUpload,
    settings: Settings,
    name: str | None,
    format: str,
    allow_duplicate: bool = False,
) -> int:
    """Unpack, open and ingest a staged upload; returns the new flight's id. The staging folder is gone after.
    Conflict when the same recording was ingested before (unless `allow_duplicate`), as `iiw ingest` refuses it."""
    final = upload.staging.with_suffix("")
    try:
        limits = ArchiveLimits(
            max_extracted_bytes=settings.upload_max_extracted_bytes,
            max_files=settings.upload_max_files,
            max_ratio=settings.upload_max_ratio,
        )
        extract_archive(upload.archive, into=upload.staging / UNPACKED_NAME, limits=limits)
        upload.archive.unlink()
        upload.staging.rename(final)
        unpacked = final / UNPACKED_NAME
        check_image_files(unpacked, max_pixels=settings.max_image_pixels)
        try:
            root = recording_root(unpacked)
            recording = open_recording(root, format=format)
            fingerprint = recording_fingerprint(root)
            if not allow_duplicate:
                with factory() as session:
                    check_duplicate(session, fingerprint, path="the upload")
            return ingest_recording(
                factory, recording=recording, data_dir=settings.data_dir, name=name, fingerprint=fingerprint
            )
        except RecordingError as error:
            raise BadInput(f"{_inside_archive(error.path, unpacked)}: {error.problem}") from None
    except BaseException:
        shutil.rmtree(upload.staging, ignore_errors=True)
        shutil.rmtree(final, ignore_errors=True)
        raise


def recording_root(unpacked: Path) -> Path:
    """The recording folder inside an unpacked archive: its one top folder, or the archive's root itself."""
    entries = list(unpacked.iterdir())
    if not entries:
        raise BadInput("the archive is empty: it should hold a recording folder")
    if len(entries) == 1 and entries[0].is_dir():
        return entries[0]
    return unpacked


def _inside_archive(path: str, unpacked: Path) -> str:
    """A path in the unpacked archive as the uploader knows it (never the server's own folders)."""
    try:
        relative = Path(path).resolve().relative_to(unpacked.resolve())
    except ValueError:
        return "the archive"
    return f"the archive's {relative.as_posix()}" if relative.parts else "the archive"
