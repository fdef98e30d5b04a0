"""finding evidence and calibrated confidence

Revision ID: 0010_finding_evidence
Revises: 0009_security
Create Date: 2026-12-17

Each finding keeps its evidence (the frames that could have seen it and those that did, as JSON) and the most
confident of its detections' own scores; its confidence becomes the calibrated probability that it is real.
A finding stored before this has no evidence: its confidence was its detections' maximum, so that is what
detector_confidence is given, and what confidence goes back to on the way down.
The columns are added and dropped in place, not by batch mode's table rebuild: on SQLite, rebuilding findings would
break 0007's trigger on review_events, which names the findings table.
"""
from __future__ import annotations

import sqlalchemy as sa

from alembic import op

revision = '0010_finding_evidence'
down_revision = '0009_security'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.add_column('findings', sa.Column('detector_confidence', sa.Float(), nullable=True))
    op.add_column('findings', sa.Column('evidence', sa.JSON(), nullable=True))
    op.execute("UPDATE findings SET detector_confidence = confidence")


def downgrade() -> None:
    op.execute("UPDATE findings SET confidence = detector_confidence WHERE detector_confidence IS NOT NULL")
    for column in ('evidence', 'detector_confidence'):
        op.execute(f"ALTER TABLE findings DROP COLUMN {column}")
