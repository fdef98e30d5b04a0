"""POST /api/uploads with real archives of a rendered recording, and with hostile archives built here: each trick is
refused with one clear 4xx naming it, and nothing is left behind (no flight, no staging folder, no file outside)."""

from __future__ import annotations

import io
import os
import shutil
import stat
import tarfile
import time
import zipfile
from pathlib import Path

import pytest
from sqlalchemy import func, select

from iiw.server.config import Settings
from iiw.server.db import make_engine, upgrade
from iiw.server.models import Flight, Frame
from tests.support import api_client

UPLOAD_LIMIT = 8 << 20


@pytest.fixture(scope="module")
def small_recording(tmp_path_factory) -> Path:
    from iiw.server.cli_commands import write_sample_flight

    return write_sample_flight(
        tmp_path_factory.mktemp("upload") / "panel-upload", trajectory="line", seed=3, frames=3, layout="native"
    )


def zip_of(folder: Path) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(folder.rglob("*")):
            archive.write(path, f"{folder.name}/{path.relative_to(folder)}")
    return buffer.getvalue()


def tar_of(folder: Path, mode: str = "w:gz") -> bytes:
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode=mode) as archive:
        archive.add(folder, arcname=folder.name)
    return buffer.getvalue()


def tar_with(*members: tarfile.TarInfo, data: dict[str, bytes] | None = None) -> bytes:
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w") as archive:
        for member in members:
            payload = (data or {}).get(member.name)
            if payload is not None:
                member.size = len(payload)
            archive.addfile(member, io.BytesIO(payload) if payload is not None else None)
    return buffer.getvalue()


def tar_member(name: str, kind: bytes = tarfile.REGTYPE, **fields) -> tarfile.TarInfo:
    info = tarfile.TarInfo(name)
    info.type = kind
    for key, value in fields.items():
        setattr(info, key, value)
    return info


def zip_with(entries: list[tuple[zipfile.ZipInfo | str, bytes]]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for info, payload in entries:
            archive.writestr(info, payload)
    return buffer.getvalue()


def zip_symlink(name: str, target: str) -> bytes:
    info = zipfile.ZipInfo(name)
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return zip_with([(info, target.encode())])


def post(client, body: bytes, **params):
    return client.post(
        "/api/uploads", content=body, params=params, headers={"Content-Type": "application/octet-stream"}
    )


def leftovers(settings: Settings) -> list[Path]:
    uploads = settings.data_dir / "uploads"
    return sorted(uploads.iterdir()) if uploads.exists() else []


def flight_count(settings: Settings) -> int:
    engine = make_engine(settings.resolved_database_url)
    with engine.connect() as connection:
        count = connection.scalar(select(func.count()).select_from(Flight))
    engine.dispose()
    return count


@pytest.mark.parametrize("packing", ["zip", "tar.gz"])
@pytest.mark.slow
def test_an_uploaded_archive_becomes_a_flight_with_every_frame(migrated_settings, small_recording, packing):
    body = zip_of(small_recording) if packing == "zip" else tar_of(small_recording)
    with api_client(migrated_settings) as client:
        response = post(client, body, name=f"uploaded {packing}")
        assert response.status_code == 201, response.text
        uploaded = response.json()
        assert uploaded["name"] == f"uploaded {packing}" and uploaded["frame_count"] == 3
        assert uploaded["upload_bytes"] == len(body)
        detail = client.get(f"/api/flights/{uploaded['flight_id']}").json()
        assert detail["status"] == "complete"
    engine = make_engine(migrated_settings.resolved_database_url)
    with engine.connect() as connection:
        frames = connection.scalar(
            select(func.count()).select_from(Frame).where(Frame.flight_id == uploaded["flight_id"])
        )
        source = connection.scalar(select(Flight.source_path).where(Flight.id == uploaded["flight_id"]))
    engine.dispose()
    assert frames == 3
    # The unpacked recording is kept as the flight's source, byte for byte what was packed.
    kept = Path(source)
    assert kept.is_relative_to((migrated_settings.data_dir / "uploads").resolve())
    for original in small_recording.rglob("*"):
        if original.is_file():
            assert (kept / original.relative_to(small_recording)).read_bytes() == original.read_bytes()
    assert not [p for p in leftovers(migrated_settings) if p.name.endswith(".partial")]


@pytest.fixture(scope="module")
def hostile_settings(tmp_path_factory) -> Settings:
    """An SQLite console with small limits; the archive checks do not depend on the database backend."""
    root = tmp_path_factory.mktemp("hostile")
    url = f"sqlite:///{root / 'iiw.sqlite3'}"
    upgrade(url)
    return Settings(
        data_dir=root / "data",
        database_url=url,
        upload_max_bytes=UPLOAD_LIMIT,
        upload_max_extracted_bytes=64 << 20,
        upload_max_files=50,
        upload_max_ratio=5.0,
    )


@pytest.fixture(scope="module")
def hostile_client(hostile_settings):
    with api_client(hostile_settings) as client:
        yield client


ZERO_BLOCK = bytes(6 << 20)
HOSTILE = {
    "parent traversal": (
        lambda: tar_with(tar_member("rec/../../escaped.txt"), data={"rec/../../escaped.txt": b"x"}),
        422,
        "climbs out of the archive",
    ),
    "zip traversal": (lambda: zip_with([("../escaped.txt", b"x")]), 422, "climbs out of the archive"),
    "absolute path": (
        lambda: tar_with(tar_member("/tmp/iiw-escaped.txt"), data={"/tmp/iiw-escaped.txt": b"x"}),
        422,
        "absolute path",
    ),
    "zip absolute path": (lambda: zip_with([(zipfile.ZipInfo("/tmp/iiw-escaped.txt"), b"x")]), 422, "absolute path"),
    "windows path": (lambda: zip_with([(zipfile.ZipInfo("rec\\..\\escaped.txt"), b"x")]), 422, "Windows path"),
    "tar symlink": (
        lambda: tar_with(tar_member("rec/link", tarfile.SYMTYPE, linkname="/etc/passwd")),
        422,
        "is a symbolic link",
    ),
    "zip symlink": (lambda: zip_symlink("rec/link", "/etc/passwd"), 422, "is a symbolic link"),
    "hard link": (
        lambda: tar_with(tar_member("rec/link", tarfile.LNKTYPE, linkname="/etc/passwd")),
        422,
        "is a hard link",
    ),
    "device file": (
        lambda: tar_with(tar_member("rec/null", tarfile.CHRTYPE, devmajor=1, devminor=3)),
        422,
        "is a device file",
    ),
    "fifo": (lambda: tar_with(tar_member("rec/pipe", tarfile.FIFOTYPE)), 422, "is a FIFO"),
    "duplicate member": (
        lambda: tar_with(tar_member("rec/a.txt"), tar_member("rec/a.txt"), data={"rec/a.txt": b"x"}),
        422,
        "twice",
    ),
    "zip bomb": (lambda: zip_with([("rec/zeros.bin", ZERO_BLOCK)]), 413, "decompression bomb"),
    "tar.gz bomb": (lambda: _gz_tar_of_zeros(), 413, "decompression bomb"),
    "too many files": (lambda: zip_with([(f"rec/{i}.txt", b"x") for i in range(60)]), 413, "more than 50 files"),
    "not an archive": (lambda: b"this is not an archive, just text" * 10, 422, "not a zip or tar archive"),
    "truncated zip": (lambda: zip_with([("rec/a.bin", bytes(range(256)) * 400)])[:-200], 422, "not a zip or tar"),
    "empty body": (lambda: b"", 422, "the upload is empty"),
    "archive without a recording": (
        lambda: zip_with([("notes/readme.txt", b"hello")]),
        422,
        "the archive's notes: is not a recognisable recording",
    ),
}


def _gz_tar_of_zeros() -> bytes:
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz") as archive:
        info = tarfile.TarInfo("rec/zeros.bin")
        info.size = len(ZERO_BLOCK)
        archive.addfile(info, io.BytesIO(ZERO_BLOCK))
    return buffer.getvalue()


@pytest.mark.parametrize("trick", HOSTILE)
def test_a_hostile_archive_is_refused_with_one_clear_message(hostile_client, hostile_settings, trick, tmp_path):
    build, status, words = HOSTILE[trick]
    before = flight_count(hostile_settings)
    response = post(hostile_client, build())
    assert response.status_code == status, response.text
    detail = response.json()["detail"]
    assert isinstance(detail, str) and words in detail and "\n" not in detail, detail
    assert flight_count(hostile_settings) == before
    assert leftovers(hostile_settings) == []
    assert not Path("/tmp/iiw-escaped.txt").exists()
    assert not (hostile_settings.data_dir / "escaped.txt").exists()
    assert not (hostile_settings.data_dir / "uploads" / "escaped.txt").exists()


def test_a_body_over_the_size_limit_is_refused_before_it_is_read(hostile_client, hostile_settings):
    response = post(hostile_client, bytes(UPLOAD_LIMIT + 1))
    assert response.status_code == 413 and "IIW_UPLOAD_MAX_BYTES" in response.json()["detail"], response.text
    assert leftovers(hostile_settings) == []


def test_a_damaged_frame_inside_a_good_archive_names_it_and_keeps_nothing(
    hostile_client, hostile_settings, small_recording, tmp_path
):
    damaged = tmp_path / small_recording.name
    shutil.copytree(small_recording, damaged)
    last = sorted((damaged / "depth").iterdir())[-1]
    last.write_bytes(last.read_bytes()[:100])
    before = flight_count(hostile_settings)
    response = post(hostile_client, zip_of(damaged))
    assert response.status_code == 422, response.text
    detail = response.json()["detail"]
    assert detail.startswith(f"the archive's {damaged.name}/depth/{last.name}:"), detail
    assert str(hostile_settings.data_dir) not in detail
    assert flight_count(hostile_settings) == before and leftovers(hostile_settings) == []
    flights = hostile_settings.data_dir / "flights"
    assert not flights.exists() or not any(flights.iterdir())


def test_a_chunked_body_is_counted_as_it_arrives(hostile_client, hostile_settings):
    """Without a Content-Length the limit still holds: the body is counted while it streams in."""

    def chunks():
        for _ in range(UPLOAD_LIMIT // (1 << 20) + 2):
            yield bytes(1 << 20)

    response = hostile_client.post(
        "/api/uploads", content=chunks(), headers={"Content-Type": "application/octet-stream"}
    )
    assert response.status_code == 413 and "IIW_UPLOAD_MAX_BYTES" in response.json()["detail"], response.text
    assert leftovers(hostile_settings) == []


def test_only_a_lead_may_upload(hostile_settings, small_recording):
    with api_client(hostile_settings, role="inspector") as client:
        response = post(client, zip_of(small_recording))
    assert response.status_code == 403
    with api_client(hostile_settings, role=None) as client:
        assert post(client, zip_of(small_recording)).status_code == 401
    assert leftovers(hostile_settings) == []


def test_staging_folders_of_killed_uploads_are_swept_once_stale(hostile_client, hostile_settings):
    from iiw.server.flights.ingest import STALE_PARTIAL_S

    uploads = hostile_settings.data_dir / "uploads"
    stale, recent = uploads / "killed-long-ago.partial", uploads / "still-arriving.partial"
    for folder in (stale, recent):
        (folder / "unpacked").mkdir(parents=True)
    old = time.time() - STALE_PARTIAL_S - 60
    os.utime(stale, (old, old))
    try:
        assert post(hostile_client, b"not an archive").status_code == 422
        assert not stale.exists() and recent.exists()
    finally:
        shutil.rmtree(recent, ignore_errors=True)
        shutil.rmtree(stale, ignore_errors=True)
    assert leftovers(hostile_settings) == []
