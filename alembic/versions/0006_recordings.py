"""recording sources and live sessions

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-13
"""
from __future__ import annotations

import sqlalchemy as sa

from alembic import op

revision = '0006'
down_revision = '0005'
branch_labels = None
depends_on = None


def upgrade() -> None:
    # source_fingerprint: sha256 of the recording's bytes, so a second ingest of the same file is reported.
    # last_frame_at: when the last live frame was committed (a "live" flight whose server stopped is marked failed
    # at the next start); dropped_frames: frames refused by back-pressure; status_detail: why a session failed.
    with op.batch_alter_table('flights', schema=None) as batch_op:
        batch_op.add_column(sa.Column('source_fingerprint', sa.String(length=80), nullable=True))
        batch_op.add_column(sa.Column('last_frame_at', sa.DateTime(timezone=True), nullable=True))
        batch_op.add_column(sa.Column('dropped_frames', sa.Integer(), nullable=False, server_default='0'))
        batch_op.add_column(sa.Column('status_detail', sa.Text(), nullable=True))
        batch_op.create_index(batch_op.f('ix_flights_source_fingerprint'), ['source_fingerprint'], unique=False)


def downgrade() -> None:
    with op.batch_alter_table('flights', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_flights_source_fingerprint'))
        batch_op.drop_column('status_detail')
        batch_op.drop_column('dropped_frames')
        batch_op.drop_column('last_frame_at')
        batch_op.drop_column('source_fingerprint')
