"""Shared fixtures: real databases (SQLite always, PostgreSQL when IIW_TEST_DATABASE_URL is set) and a real
sample flight rendered and ingested through the same code a user runs."""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url

from iiw.server.config import Settings
from iiw.server.db import make_engine, session_factory, upgrade
from tests.support import ingest_into

SHARED_DATA = Settings().shared_data_dir
POSTGRES_URL = os.environ.get("IIW_TEST_DATABASE_URL")
SAMPLE_FRAMES = 14

DATABASES = ["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)]


def shared_data(*parts: str) -> Path:
    """A path under ../shared/data; the calling test skips when it is absent (a user's machine has none)."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"shared data not available: {path}")
    return path


@pytest.fixture(scope="session")
def postgres_server_url() -> str:
    if not POSTGRES_URL:
        pytest.skip("PostgreSQL tests need IIW_TEST_DATABASE_URL (set by .ci/run)")
    return POSTGRES_URL


def _fresh_postgres_database(server_url: str) -> tuple[str, callable]:
    """Create an empty, uniquely named database on the test server; returns its URL and a dropper."""
    name = f"iiw_test_{uuid.uuid4().hex[:12]}"
    admin = create_engine(server_url, isolation_level="AUTOCOMMIT")
    with admin.connect() as connection:
        connection.execute(text(f'CREATE DATABASE "{name}"'))
    url = make_url(server_url).set(database=name).render_as_string(hide_password=False)

    def drop() -> None:
        with admin.connect() as connection:
            connection.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()

    return url, drop


def pytest_generate_tests(metafunc) -> None:
    """Every test that reaches a database fixture runs once per backend in DATABASES.

    The backend is one session-scoped parameter shared by all database fixtures, so a test using both `ingested`
    and `migrated_settings` runs twice (not four times), and pytest groups the tests by backend so the session's
    `ingested` flight is built once per backend. A test that parametrises `database_url` itself keeps its own list.
    """
    if "database_backend" not in metafunc.fixturenames:
        return
    explicit = {
        name.strip()
        for mark in metafunc.definition.iter_markers("parametrize")
        for name in (mark.args[0].split(",") if isinstance(mark.args[0], str) else mark.args[0])
    }
    if not explicit & {"database_url", "database_backend"}:
        metafunc.parametrize("database_backend", DATABASES, indirect=True, scope="session")


@pytest.fixture(scope="session")
def database_backend(request) -> str:
    """ "sqlite" or "postgresql": the backend of this test's database fixtures (see pytest_generate_tests)."""
    backend = getattr(request, "param", "sqlite")
    if backend == "postgresql":
        request.getfixturevalue("postgres_server_url")
    return backend


@contextmanager
def _empty_database(request, folder: Path, backend: str) -> Iterator[str]:
    """The URL of an empty database: an SQLite file in `folder`, or a fresh PostgreSQL database dropped after."""
    if backend == "sqlite":
        yield f"sqlite:///{folder / 'iiw.sqlite3'}"
        return
    url, drop = _fresh_postgres_database(request.getfixturevalue("postgres_server_url"))
    try:
        yield url
    finally:
        drop()


@pytest.fixture
def database_url(request, tmp_path, database_backend) -> Iterator[str]:
    """An empty database URL: SQLite in tmp_path, or a fresh PostgreSQL database, per `database_backend`."""
    with _empty_database(request, tmp_path, getattr(request, "param", database_backend)) as url:
        yield url


@pytest.fixture(scope="module")
def module_database_url(request, tmp_path_factory, database_backend) -> Iterator[str]:
    """An empty database shared by one test module's tests (for modules whose tests build on data they change),
    on the module's backend; migrate it yourself (server.db.upgrade)."""
    with _empty_database(request, tmp_path_factory.mktemp("module-db"), database_backend) as url:
        yield url


@pytest.fixture
def migrated_settings(database_url, tmp_path) -> Settings:
    """Settings on an empty database migrated to head, with its own data dir."""
    upgrade(database_url)
    return Settings(data_dir=tmp_path / "data", database_url=database_url)


@pytest.fixture(scope="session")
def sample_recording(tmp_path_factory) -> Path:
    """A short native-format sample flight (line trajectory, seed 0), rendered once per test session."""
    from iiw.server.cli_commands import write_sample_flight

    out = tmp_path_factory.mktemp("recordings") / "sample-line-s0"
    return write_sample_flight(out, trajectory="line", seed=0, frames=SAMPLE_FRAMES, layout="native")


@pytest.fixture(scope="session")
def ingested(request, tmp_path_factory, sample_recording, database_backend) -> Iterator[tuple[Settings, int]]:
    """(settings, flight_id): the sample flight ingested once per test session and backend.

    Tests that use it only read; tests that change data build their own database.
    """
    root = tmp_path_factory.mktemp("ingested")
    with _empty_database(request, root, database_backend) as url:
        upgrade(url)
        settings = Settings(data_dir=root / "data", database_url=url, viser_port=8190)
        yield settings, ingest_into(settings, sample_recording)


@pytest.fixture(scope="module")
def db(ingested):
    """A read-only session on the `ingested` database."""
    engine = make_engine(ingested[0].resolved_database_url)
    with session_factory(engine)() as session:
        yield session
    engine.dispose()


@pytest.fixture(scope="module")
def flight(ingested, db):
    """The `ingested` flight's row."""
    from iiw.server.models import Flight

    return db.get(Flight, ingested[1])


@pytest.fixture(scope="session")
def tiny_recording(tmp_path_factory) -> Path:
    """A 3-frame native sample flight (line, seed 1): quick to ingest for tests that need a flight to change."""
    from iiw.server.cli_commands import write_sample_flight

    out = tmp_path_factory.mktemp("recordings") / "sample-tiny-s1"
    return write_sample_flight(out, trajectory="line", seed=1, frames=3, layout="native")


@pytest.fixture
def own_flight(migrated_settings, tiny_recording) -> tuple[Settings, int]:
    """(settings, flight_id): `tiny_recording` ingested into this test's own database (per backend), free to
    change."""
    return migrated_settings, ingest_into(migrated_settings, tiny_recording)


@pytest.fixture(scope="module")
def browser():
    """Debian's headless chromium (see tests/support.py), one per test module."""
    from tests.support import launched_chromium

    with launched_chromium() as launched:
        yield launched
