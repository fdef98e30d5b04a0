"""the 1-sigma uncertainty of a crack's fused length

Revision ID: 0013_length_sigma
Revises: 0012_domain_check
Create Date: 2026-12-20

findings.length_sigma_mm: the spread of the per-view lengths a crack was fused from
(iiw.pipelines.fusion.multiview.FusedCrack.length_sigma_m, in millimetres). None for a finding stored before it was
kept, for a finding that is not a crack, and for one seen from too few views to have a spread.
"""

from __future__ import annotations

import sqlalchemy as sa

from alembic import op

revision = "0013_length_sigma"
down_revision = "0012_domain_check"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.add_column("findings", sa.Column("length_sigma_mm", sa.Float(), nullable=True))


def downgrade() -> None:
    # In place, as 0010 does: batch mode would rebuild findings and, on SQLite, break 0007's review_events trigger.
    op.execute("ALTER TABLE findings DROP COLUMN length_sigma_mm")
