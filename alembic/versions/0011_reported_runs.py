"""reported runs, sign-offs that name what they signed, and a review history no deletion can take

Revision ID: 0011_reported_runs
Revises: 0010_finding_evidence
Create Date: 2026-12-18

flights.reported_run: the number of the run the flight reports (findings list, exports, report); a later run only
replaces it when a lead promotes it. An existing flight reports what it showed before: its latest complete run.
findings.not_found_again_in: the reported run in whose list a finding of an earlier reported run stays, because that
run did not find it again. findings.archived_at: a finding a live session merged into another, kept (with its review
history) but listed nowhere. signoffs.run_number and signoffs.signed_state: the run a lead signed and a hash of its
reviews then; an existing sign-off is taken to have signed its flight's reported run, in a state nobody recorded.

The review_events delete trigger of 0007 let a delete through once the event's finding was gone, so deleting a
finding took its history with it; now every delete is refused, a finding's deletion included. Columns are added
in place (batch mode would rebuild findings and, on SQLite, break the trigger, which names that table).
"""
from __future__ import annotations

import sqlalchemy as sa

from alembic import op

revision = '0011_reported_runs'
down_revision = '0010_finding_evidence'
branch_labels = None
depends_on = None

REFUSAL = "the review history is append-only: an event cannot be deleted"
SQLITE_TRIGGER = """CREATE TRIGGER review_events_no_delete BEFORE DELETE ON review_events
    {condition}BEGIN SELECT RAISE(ABORT, '{refusal}'); END"""
SQLITE_0007_CONDITION = "WHEN EXISTS (SELECT 1 FROM findings WHERE findings.id = OLD.finding_id)\n    "
POSTGRESQL_REFUSE_ALWAYS = f"""CREATE OR REPLACE FUNCTION review_events_refuse_delete() RETURNS trigger
    LANGUAGE plpgsql AS $$
    BEGIN
        RAISE EXCEPTION '{REFUSAL}' USING ERRCODE = 'integrity_constraint_violation';
    END $$"""
POSTGRESQL_0007 = f"""CREATE OR REPLACE FUNCTION review_events_refuse_delete() RETURNS trigger LANGUAGE plpgsql AS $$
    BEGIN
        IF TG_LEVEL = 'ROW' THEN
            IF NOT EXISTS (SELECT 1 FROM findings WHERE findings.id = OLD.finding_id) THEN
                RETURN OLD;
            END IF;
        END IF;
        RAISE EXCEPTION '{REFUSAL}' USING ERRCODE = 'integrity_constraint_violation';
    END $$"""
COLUMNS = (
    ('flights', sa.Column('reported_run', sa.Integer(), nullable=False, server_default='1')),
    ('findings', sa.Column('not_found_again_in', sa.Integer(), nullable=True)),
    ('findings', sa.Column('archived_at', sa.DateTime(timezone=True), nullable=True)),
    ('signoffs', sa.Column('run_number', sa.Integer(), nullable=True)),
    ('signoffs', sa.Column('signed_state', sa.String(length=64), nullable=True)),
)


def _refuse_every_delete(*, always: bool) -> None:
    dialect = op.get_bind().dialect.name
    if dialect == 'sqlite':
        op.execute("DROP TRIGGER IF EXISTS review_events_no_delete")
        condition = "" if always else SQLITE_0007_CONDITION
        op.execute(SQLITE_TRIGGER.format(condition=condition, refusal=REFUSAL))
    elif dialect == 'postgresql':
        op.execute(POSTGRESQL_REFUSE_ALWAYS if always else POSTGRESQL_0007)
    else:
        raise NotImplementedError(f"the append-only review history is written for SQLite and PostgreSQL, not {dialect}")


def upgrade() -> None:
    for table, column in COLUMNS:
        op.add_column(table, column)
    op.execute(
        "UPDATE flights SET reported_run = (SELECT max(number) FROM processing_runs "
        "WHERE processing_runs.flight_id = flights.id AND processing_runs.status = 'complete') "
        "WHERE EXISTS (SELECT 1 FROM processing_runs "
        "WHERE processing_runs.flight_id = flights.id AND processing_runs.status = 'complete')"
    )
    op.execute("UPDATE signoffs SET run_number = (SELECT reported_run FROM flights WHERE flights.id = signoffs.flight_id)")
    _refuse_every_delete(always=True)


def downgrade() -> None:
    _refuse_every_delete(always=False)
    for table, column in reversed(COLUMNS):
        op.execute(f"ALTER TABLE {table} DROP COLUMN {column.name}")
