"""Shared fixtures: real databases (SQLite always, PostgreSQL when IIW_TEST_DATABASE_URL is set) and a real
sample flight rendered and ingested through the same code a user runs."""
from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url

from server.config import Settings
from server.db import make_engine, session_factory, upgrade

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


@pytest.fixture
def database_url(request, tmp_path) -> Iterator[str]:
    """An empty database URL: SQLite in tmp_path, or a fresh PostgreSQL database when parametrised so."""
    backend = getattr(request, "param", "sqlite")
    if backend == "sqlite":
        yield f"sqlite:///{tmp_path / 'iiw.sqlite3'}"
        return
    url, drop = _fresh_postgres_database(request.getfixturevalue("postgres_server_url"))
    yield url
    drop()


@pytest.fixture
def migrated_settings(database_url, tmp_path) -> Settings:
    """Settings on an empty database migrated to head, with its own data dir."""
    upgrade(database_url)
    return Settings(data_dir=tmp_path / "data", database_url=database_url)


@pytest.fixture(scope="session")
def sample_recording(tmp_path_factory) -> Path:
    """A short native-format sample flight (line trajectory, seed 0), rendered once per test session."""
    from server.cli_commands import write_sample_flight

    out = tmp_path_factory.mktemp("recordings") / "sample-line-s0"
    return write_sample_flight(out, trajectory="line", seed=0, frames=SAMPLE_FRAMES, layout="native")


@pytest.fixture(scope="session")
def ingested(tmp_path_factory, sample_recording) -> tuple[Settings, int]:
    """(settings, flight_id): the sample flight ingested into a SQLite database, once per test session.

    Tests that use it only read; tests that change data build their own database.
    """
    from pipelines.recordings import open_recording
    from server.flights.ingest import ingest_recording

    root = tmp_path_factory.mktemp("ingested")
    url = f"sqlite:///{root / 'iiw.sqlite3'}"
    upgrade(url)
    settings = Settings(data_dir=root / "data", database_url=url, viser_port=8190)
    factory = session_factory(make_engine(url))
    flight_id = ingest_recording(factory, recording=open_recording(sample_recording), data_dir=settings.data_dir)
    return settings, flight_id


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
    from server.models import Flight

    return db.get(Flight, ingested[1])
