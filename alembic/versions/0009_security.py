"""security: disabled accounts, user names unique whatever their case, atomic sign-in throttling

Revision ID: 0009_security
Revises: 0008_whole_camera
Create Date: 2026-12-15

users.disabled_at marks an account an admin disabled. A unique index on lower(name) refuses "Viewer" beside
"viewer" (an existing database holding such a pair must rename one first: the upgrade stops on it).
login_throttles holds, per account name and per client address, the failed tries and when the next may be made.
"""
from __future__ import annotations

import sqlalchemy as sa

from alembic import op

revision = '0009_security'
down_revision = '0008_whole_camera'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.add_column('users', sa.Column('disabled_at', sa.DateTime(timezone=True), nullable=True))
    op.create_index('uq_users_lower_name', 'users', [sa.text('lower(name)')], unique=True)
    op.create_table(
        'login_throttles',
        sa.Column('key', sa.String(length=120), nullable=False),
        sa.Column('failures', sa.Integer(), nullable=False),
        sa.Column('next_try_at', sa.DateTime(timezone=True), nullable=False),
        sa.PrimaryKeyConstraint('key'),
    )


def downgrade() -> None:
    op.drop_table('login_throttles')
    op.drop_index('uq_users_lower_name', table_name='users')
    with op.batch_alter_table('users', schema=None) as batch_op:
        batch_op.drop_column('disabled_at')
