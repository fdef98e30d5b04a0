"""finding geometry and uncertainty

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-13
"""
from __future__ import annotations

import sqlalchemy as sa

from alembic import op

revision = '0004'
down_revision = '0003'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('findings', schema=None) as batch_op:
        batch_op.add_column(sa.Column('covariance', sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column('width_max_mm', sa.Float(), nullable=True))
        batch_op.add_column(sa.Column('width_mean_mm', sa.Float(), nullable=True))
        batch_op.add_column(sa.Column('polyline', sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('findings', schema=None) as batch_op:
        batch_op.drop_column('polyline')
        batch_op.drop_column('width_mean_mm')
        batch_op.drop_column('width_max_mm')
        batch_op.drop_column('covariance')
