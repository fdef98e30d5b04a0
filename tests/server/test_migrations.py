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


def test_finding_evidence_keeps_the_old_confidence_as_the_detectors_and_gives_it_back(database_url):
    # A finding stored before evidence was kept: its confidence was its detections' maximum, 0.87.
    upgrade(database_url, "0009_security")
    engine = make_engine(database_url)
    now = "2026-12-17 00:00:00"
    with engine.begin() as connection:
        connection.execute(
            text(f"INSERT INTO structures (id, kind, identifier, created_at) VALUES (1, 'a', 'b', '{now}')")
        )
        connection.execute(
            text(
                "INSERT INTO flights (id, name, structure_id, source_path, source_format, status, frame_count, "
                "artefact_dir, pipeline, fusion_gate_m, created_at, dropped_frames) VALUES "
                f"(1, 'f', 1, 'p', 'native', 'complete', 0, 'd', '{{}}', 0.15, '{now}', 0)"
            )
        )
        connection.execute(
            text(
                "INSERT INTO processing_runs (id, flight_id, number, status, pipeline, frame_count, frames_done, "
                f"created_at) VALUES (1, 1, 1, 'complete', '{{}}', 0, 0, '{now}')"
            )
        )
        connection.execute(
            text(
                "INSERT INTO findings (id, flight_id, run_id, kind, x, y, z, confidence, observation_count, status, "
                f"version, created_at, updated_at) VALUES (1, 1, 1, 'crack', 0, 0, 1, 0.87, 3, 'new', 1, '{now}', '{now}')"
            )
        )
    upgrade(database_url, "0010_finding_evidence")
    with engine.begin() as connection:
        row = connection.execute(text("SELECT confidence, detector_confidence, evidence FROM findings")).one()
        assert tuple(row) == (0.87, 0.87, None)
        # Calibrated since: the way down gives the finding its detections' maximum back.
        connection.execute(text("UPDATE findings SET confidence = 0.12"))
    downgrade(database_url, "0009_security")
    with engine.connect() as connection:
        assert connection.scalar(text("SELECT confidence FROM findings")) == 0.87
    engine.dispose()
