"""the whole camera: distortion and the stereo right camera

Revision ID: 0008_whole_camera
Revises: 0007
Create Date: 2026-12-14

A flight's camera row keeps everything of pipelines.frames.CameraModel, so a run that processes the stored frames
again undistorts them and, for a stereo-only flight, computes their depth from the pair as the ingest did. Existing
cameras had neither: they get no distortion and no right camera, which is what they were processed with.
"""
from __future__ import annotations

import sqlalchemy as sa

from alembic import op

revision = '0008_whole_camera'
down_revision = '0007'
branch_labels = None
depends_on = None

RIGHT_FLOATS = ('right_fx', 'right_fy', 'right_cx', 'right_cy', 'right_baseline_m')


def upgrade() -> None:
    with op.batch_alter_table('cameras', schema=None) as batch_op:
        batch_op.add_column(sa.Column('distortion', sa.JSON(), nullable=False, server_default='[]'))
        for name in RIGHT_FLOATS:
            batch_op.add_column(sa.Column(name, sa.Float(), nullable=True))
        batch_op.add_column(sa.Column('right_distortion', sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column('right_from_left', sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('cameras', schema=None) as batch_op:
        batch_op.drop_column('right_from_left')
        batch_op.drop_column('right_distortion')
        for name in reversed(RIGHT_FLOATS):
            batch_op.drop_column(name)
        batch_op.drop_column('distortion')
