"""rivets found by the IIW detector

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-13
"""
from __future__ import annotations

import sqlalchemy as sa

from alembic import op

revision = '0003'
down_revision = '0002'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table('rivets',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('flight_id', sa.Integer(), nullable=False),
    sa.Column('run_id', sa.Integer(), nullable=False),
    sa.Column('x', sa.Float(), nullable=True),
    sa.Column('y', sa.Float(), nullable=True),
    sa.Column('z', sa.Float(), nullable=True),
    sa.Column('observation_count', sa.Integer(), nullable=False),
    sa.ForeignKeyConstraint(['flight_id'], ['flights.id'], ondelete='CASCADE'),
    sa.ForeignKeyConstraint(['run_id'], ['processing_runs.id'], ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id')
    )
    with op.batch_alter_table('rivets', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_rivets_flight_id'), ['flight_id'], unique=False)
        batch_op.create_index(batch_op.f('ix_rivets_run_id'), ['run_id'], unique=False)
    op.create_table('rivet_sightings',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('rivet_id', sa.Integer(), nullable=False),
    sa.Column('frame_id', sa.Integer(), nullable=False),
    sa.Column('u', sa.Float(), nullable=False),
    sa.Column('v', sa.Float(), nullable=False),
    sa.Column('radius_px', sa.Float(), nullable=False),
    sa.Column('x', sa.Float(), nullable=True),
    sa.Column('y', sa.Float(), nullable=True),
    sa.Column('z', sa.Float(), nullable=True),
    sa.ForeignKeyConstraint(['frame_id'], ['frames.id'], ondelete='CASCADE'),
    sa.ForeignKeyConstraint(['rivet_id'], ['rivets.id'], ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id')
    )
    with op.batch_alter_table('rivet_sightings', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_rivet_sightings_frame_id'), ['frame_id'], unique=False)
        batch_op.create_index(batch_op.f('ix_rivet_sightings_rivet_id'), ['rivet_id'], unique=False)


def downgrade() -> None:
    with op.batch_alter_table('rivet_sightings', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_rivet_sightings_rivet_id'))
        batch_op.drop_index(batch_op.f('ix_rivet_sightings_frame_id'))
    op.drop_table('rivet_sightings')
    with op.batch_alter_table('rivets', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_rivets_run_id'))
        batch_op.drop_index(batch_op.f('ix_rivets_flight_id'))
    op.drop_table('rivets')
