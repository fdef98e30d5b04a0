"""the report's header and structure frame of a flight

Revision ID: 0015_report_metadata
Revises: 0013_length_sigma
Create Date: 2026-12-21

flights.report_metadata: iiw.server.reports.metadata.ReportMetadata (aircraft, zone, task card and references, method,
equipment, lighting, inspector, work orders), entered per flight; None until someone enters it.
flights.structure_frame: iiw.server.structures.frame.StructureFrame (an origin and three named axes in the flight's
world: station, stringer and buttline or waterline on an aircraft); None until defined, and the report then gives
positions in the flight's world frame.
"""

from __future__ import annotations

import sqlalchemy as sa

from alembic import op

revision = "0015_report_metadata"
down_revision = "0013_length_sigma"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.add_column("flights", sa.Column("report_metadata", sa.JSON(), nullable=True))
    op.add_column("flights", sa.Column("structure_frame", sa.JSON(), nullable=True))


def downgrade() -> None:
    # In place, as 0012 does: batch mode would rebuild flights, which the other tables' foreign keys name.
    op.execute("ALTER TABLE flights DROP COLUMN structure_frame")
    op.execute("ALTER TABLE flights DROP COLUMN report_metadata")
