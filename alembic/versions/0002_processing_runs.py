"""enhancement chains and processing runs

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13
"""
from __future__ import annotations

import sqlalchemy as sa

from alembic import op

revision = '0002'
down_revision = '0001'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table('processing_runs',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('flight_id', sa.Integer(), nullable=False),
    sa.Column('number', sa.Integer(), nullable=False),
    sa.Column('status', sa.String(length=20), nullable=False),
    sa.Column('pipeline', sa.JSON(), nullable=False),
    sa.Column('frame_count', sa.Integer(), nullable=False),
    sa.Column('frames_done', sa.Integer(), nullable=False),
    sa.Column('error', sa.Text(), nullable=True),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('completed_at', sa.DateTime(timezone=True), nullable=True),
    sa.ForeignKeyConstraint(['flight_id'], ['flights.id'], ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id'),
    sa.UniqueConstraint('flight_id', 'number')
    )
    with op.batch_alter_table('processing_runs', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_processing_runs_flight_id'), ['flight_id'], unique=False)
    with op.batch_alter_table('flights', schema=None) as batch_op:
        batch_op.add_column(sa.Column('default_chain', sa.JSON(), nullable=True))
    with op.batch_alter_table('frames', schema=None) as batch_op:
        batch_op.add_column(sa.Column('right_path', sa.Text(), nullable=True))

    # Every flight ingested before runs existed becomes its own run 1, owning its detections and findings.
    op.execute(
        "INSERT INTO processing_runs (flight_id, number, status, pipeline, frame_count, frames_done, created_at, "
        "completed_at) SELECT id, 1, status, pipeline, frame_count, frame_count, created_at, completed_at FROM flights"
    )
    for table in ('detections', 'findings'):
        with op.batch_alter_table(table, schema=None) as batch_op:
            batch_op.add_column(sa.Column('run_id', sa.Integer(), nullable=True))
    op.execute(
        "UPDATE detections SET run_id = (SELECT r.id FROM processing_runs r JOIN frames f ON f.flight_id = r.flight_id "
        "WHERE f.id = detections.frame_id AND r.number = 1)"
    )
    op.execute(
        "UPDATE findings SET run_id = (SELECT r.id FROM processing_runs r WHERE r.flight_id = findings.flight_id "
        "AND r.number = 1)"
    )
    for table in ('detections', 'findings'):
        with op.batch_alter_table(table, schema=None) as batch_op:
            batch_op.alter_column('run_id', existing_type=sa.Integer(), nullable=False)
            batch_op.create_index(batch_op.f(f'ix_{table}_run_id'), ['run_id'], unique=False)
            batch_op.create_foreign_key(f'fk_{table}_run_id', 'processing_runs', ['run_id'], ['id'], ondelete='CASCADE')


def downgrade() -> None:
    # Only run 1 (the ingest) has a place in the old schema: later runs' results go with their runs.
    op.execute(
        "DELETE FROM findings WHERE run_id IN (SELECT id FROM processing_runs WHERE number <> 1)"
    )
    op.execute(
        "DELETE FROM detections WHERE run_id IN (SELECT id FROM processing_runs WHERE number <> 1)"
    )
    for table in ('findings', 'detections'):
        with op.batch_alter_table(table, schema=None) as batch_op:
            batch_op.drop_constraint(f'fk_{table}_run_id', type_='foreignkey')
            batch_op.drop_index(batch_op.f(f'ix_{table}_run_id'))
            batch_op.drop_column('run_id')
    with op.batch_alter_table('frames', schema=None) as batch_op:
        batch_op.drop_column('right_path')
    with op.batch_alter_table('flights', schema=None) as batch_op:
        batch_op.drop_column('default_chain')
    with op.batch_alter_table('processing_runs', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_processing_runs_flight_id'))
    op.drop_table('processing_runs')
