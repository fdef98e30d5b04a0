"""Engine, sessions and migrations. The schema belongs to Alembic; the app refuses a database not at its head."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import Engine, create_engine, event
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

from alembic import command
from iiw.server.assets import asset_dir
from iiw.server.config import Settings
from iiw.server.errors import SchemaOutOfDate


def make_engine(url: str) -> Engine:
    """An engine for `url`; SQLite gets foreign keys enforced and a busy timeout for concurrent readers."""
    if url.startswith("sqlite"):
        engine = create_engine(url, connect_args={"timeout": 30, "check_same_thread": False})

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_connection, _record) -> None:
            cursor = dbapi_connection.cursor()
            cursor.execute("PRAGMA foreign_keys=ON")
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.close()

        return engine
    return create_engine(url, pool_pre_ping=True)


def alembic_config(url: str) -> Config:
    config = Config()
    config.set_main_option("script_location", str(asset_dir("migrations")))
    config.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return config


def head_revision() -> str | None:
    return ScriptDirectory.from_config(alembic_config("sqlite://")).get_current_head()


def current_revision(engine: Engine) -> str | None:
    with engine.connect() as connection:
        return MigrationContext.configure(connection).get_current_revision()


def upgrade(url: str, revision: str = "head") -> None:
    """Run the migrations up to `revision` on the database at `url`."""
    command.upgrade(alembic_config(url), revision)


def downgrade(url: str, revision: str) -> None:
    command.downgrade(alembic_config(url), revision)


def prepare_database(settings: Settings) -> Engine:
    """The engine for the configured database, checked to be at the migration head.

    The embedded SQLite default upgrades itself; any other database must be upgraded with `iiw db upgrade`.
    """
    url = settings.resolved_database_url
    if settings.embedded_database:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        upgrade(url)
    engine = make_engine(url)
    try:
        current = current_revision(engine)
    except SQLAlchemyError as error:
        raise SchemaOutOfDate(f"cannot reach the database at {engine.url!r}: {error.__class__.__name__}") from None
    head = head_revision()
    if current != head:
        raise SchemaOutOfDate(
            f"the database {engine.url!r} is at migration {current or 'none'}, not {head}: run `iiw db upgrade`"
        )
    return engine


def session_factory(engine: Engine) -> sessionmaker[Session]:
    return sessionmaker(engine, expire_on_commit=False)


@contextmanager
def transaction(factory: sessionmaker[Session]) -> Iterator[Session]:
    """A session whose work is committed together at the end, or rolled back whole on any error."""
    with factory() as session:
        with session.begin():
            yield session
