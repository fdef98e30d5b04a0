"""The Alembic chain on SQLite and PostgreSQL: every step up and down restores the schema exactly, and the head
matches the domain model in server/models.py."""

from __future__ import annotations

from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import inspect, text

from iiw.server.db import alembic_config, current_revision, downgrade, head_revision, make_engine, upgrade
from iiw.server.models import Base


def chain() -> list[str]:
    """Revision ids from the first migration to the head."""
    script = ScriptDirectory.from_config(alembic_config("sqlite://"))
    return [revision.revision for revision in reversed(list(script.walk_revisions("base", "heads")))]


def schema(engine) -> dict:
    """Everything a migration may change, in a comparable form: tables, columns, keys, indexes and triggers."""
    inspector = inspect(engine)
    tables = {}
    for table in sorted(set(inspector.get_table_names()) - {"alembic_version"}):
        tables[table] = {
            "columns": [(c["name"], str(c["type"]), c["nullable"]) for c in inspector.get_columns(table)],
            "primary_key": inspector.get_pk_constraint(table)["constrained_columns"],
            "foreign_keys": sorted(
                (
                    tuple(fk["constrained_columns"]),
                    fk["referred_table"],
                    tuple(fk["referred_columns"]),
                    (fk.get("options") or {}).get("ondelete"),
                )
                for fk in inspector.get_foreign_keys(table)
            ),
            "indexes": sorted(
                (ix["name"], tuple(ix["column_names"]), bool(ix["unique"])) for ix in inspector.get_indexes(table)
            ),
            "unique": sorted(tuple(u["column_names"]) for u in inspector.get_unique_constraints(table)),
        }
    with engine.connect() as connection:
        if engine.dialect.name == "sqlite":
            triggers = connection.scalars(text("SELECT name FROM sqlite_master WHERE type = 'trigger'")).all()
        else:
            triggers = connection.scalars(
                text("SELECT DISTINCT trigger_name FROM information_schema.triggers WHERE trigger_schema = 'public'")
            ).all()
    return {"tables": tables, "triggers": sorted(triggers)}


def test_every_migration_steps_up_and_down_and_up_again(database_url):
    revisions = chain()
    assert revisions[-1] == head_revision() and len(revisions) >= 7
    engine = make_engine(database_url)
    snapshots = [schema(engine)]
    assert snapshots[0] == {"tables": {}, "triggers": []}
    for revision in revisions:
        upgrade(database_url, revision)
        assert current_revision(engine) == revision
        snapshots.append(schema(engine))
    head = snapshots[-1]
    assert "review_events" in head["tables"] and head["triggers"], "0007 makes the review history append-only"
    for step in range(len(revisions) - 1, -1, -1):
        downgrade(database_url, revisions[step - 1] if step else "base")
        assert schema(engine) == snapshots[step], f"downgrade from {revisions[step]} did not restore the schema"
    assert current_revision(engine) is None
    upgrade(database_url)
    assert schema(engine) == head
    engine.dispose()


def test_the_migrated_head_matches_the_domain_model(migrated_settings):
    engine = make_engine(migrated_settings.resolved_database_url)
    with engine.connect() as connection:
        differences = compare_metadata(MigrationContext.configure(connection), Base.metadata)
    engine.dispose()
    assert differences == [], "server/models.py and alembic/versions differ; write the migration for:\n" + "\n".join(
        map(str, differences)
    )
