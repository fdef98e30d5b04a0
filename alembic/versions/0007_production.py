"""production footing: the review history cannot be deleted either

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-13

0005 makes the database refuse UPDATE on review_events; this adds the refusal of DELETE (and, on PostgreSQL,
TRUNCATE), on SQLite and PostgreSQL, whatever client writes to the database. Deleting a finding (or its flight or run)
still removes its events through ON DELETE CASCADE: the trigger lets a delete through only when the event's finding
is already gone, so history goes with its finding, never alone.
SQLite drops a table's triggers when batch mode rebuilds it: a later migration that alters review_events on SQLite
must create them again.
"""
from __future__ import annotations

from alembic import op

revision = '0007'
down_revision = '0006'
branch_labels = None
depends_on = None

REFUSAL = "the review history is append-only: an event cannot be deleted"

SQLITE_UP = [
    f"""CREATE TRIGGER review_events_no_delete BEFORE DELETE ON review_events
    WHEN EXISTS (SELECT 1 FROM findings WHERE findings.id = OLD.finding_id)
    BEGIN SELECT RAISE(ABORT, '{REFUSAL}'); END""",
]
SQLITE_DOWN = ["DROP TRIGGER IF EXISTS review_events_no_delete"]

POSTGRESQL_UP = [
    f"""CREATE FUNCTION review_events_refuse_delete() RETURNS trigger LANGUAGE plpgsql AS $$
    BEGIN
        IF TG_LEVEL = 'ROW' THEN
            IF NOT EXISTS (SELECT 1 FROM findings WHERE findings.id = OLD.finding_id) THEN
                RETURN OLD;
            END IF;
        END IF;
        RAISE EXCEPTION '{REFUSAL}' USING ERRCODE = 'integrity_constraint_violation';
    END $$""",
    """CREATE TRIGGER review_events_no_delete BEFORE DELETE ON review_events
    FOR EACH ROW EXECUTE FUNCTION review_events_refuse_delete()""",
    """CREATE TRIGGER review_events_no_truncate BEFORE TRUNCATE ON review_events
    FOR EACH STATEMENT EXECUTE FUNCTION review_events_refuse_delete()""",
]
POSTGRESQL_DOWN = [
    "DROP TRIGGER IF EXISTS review_events_no_truncate ON review_events",
    "DROP TRIGGER IF EXISTS review_events_no_delete ON review_events",
    "DROP FUNCTION IF EXISTS review_events_refuse_delete()",
]


def _statements(*, up: bool) -> list[str]:
    dialect = op.get_bind().dialect.name
    if dialect == "sqlite":
        return SQLITE_UP if up else SQLITE_DOWN
    if dialect == "postgresql":
        return POSTGRESQL_UP if up else POSTGRESQL_DOWN
    raise NotImplementedError(f"the append-only review history is written for SQLite and PostgreSQL, not {dialect}")


def upgrade() -> None:
    for statement in _statements(up=True):
        op.execute(statement)


def downgrade() -> None:
    for statement in _statements(up=False):
        op.execute(statement)
