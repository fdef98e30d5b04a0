"""the domain check of a flight: whether its recording looks like a structure surface the detectors were built for

Revision ID: 0012_domain_check
Revises: 0011_reported_runs
Create Date: 2026-12-19

flights.domain_check: iiw.pipelines.domain.DomainCheck.record(), computed at ingest; None for a flight ingested
before the check existed (or a live session), which the console shows as "not checked".
"""

from __future__ import annotations

import sqlalchemy as sa

from alembic import op

revision = "0012_domain_check"
down_revision = "0011_reported_runs"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.add_column("flights", sa.Column("domain_check", sa.JSON(), nullable=True))


def downgrade() -> None:
    # In place, as 0010 does: batch mode would rebuild flights, which the other tables' foreign keys name.
    op.execute("ALTER TABLE flights DROP COLUMN domain_check")
