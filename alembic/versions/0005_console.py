"""accounts, dispositions, second opinions

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-13
"""
from __future__ import annotations

import sqlalchemy as sa

from alembic import op

revision = '0005'
down_revision = '0004'
branch_labels = None
depends_on = None

# The review history is append-only: the database itself refuses to rewrite an event.
_SQLITE_TRIGGER = """
CREATE TRIGGER review_events_append_only BEFORE UPDATE ON review_events
BEGIN SELECT RAISE(ABORT, 'the review history is append-only'); END
"""
_POSTGRES_FUNCTION = """
CREATE FUNCTION review_events_append_only() RETURNS trigger AS $$
BEGIN RAISE EXCEPTION 'the review history is append-only'; END $$ LANGUAGE plpgsql
"""
_POSTGRES_TRIGGER = """
CREATE TRIGGER review_events_append_only BEFORE UPDATE ON review_events
FOR EACH ROW EXECUTE FUNCTION review_events_append_only()
"""


def upgrade() -> None:
    op.create_table('users',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('name', sa.String(length=80), nullable=False),
    sa.Column('password_hash', sa.String(length=200), nullable=False),
    sa.Column('role', sa.String(length=20), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.PrimaryKeyConstraint('id'),
    sa.UniqueConstraint('name')
    )
    op.create_table('auth_sessions',
    sa.Column('token_hash', sa.String(length=64), nullable=False),
    sa.Column('user_id', sa.Integer(), nullable=False),
    sa.Column('csrf_token', sa.String(length=64), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('expires_at', sa.DateTime(timezone=True), nullable=False),
    sa.ForeignKeyConstraint(['user_id'], ['users.id'], ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('token_hash')
    )
    op.create_index('ix_auth_sessions_user_id', 'auth_sessions', ['user_id'])
    op.create_table('login_attempts',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('name', sa.String(length=80), nullable=False),
    sa.Column('client', sa.String(length=80), nullable=False),
    sa.Column('succeeded', sa.Boolean(), nullable=False),
    sa.Column('at', sa.DateTime(timezone=True), nullable=False),
    sa.PrimaryKeyConstraint('id')
    )
    op.create_index('ix_login_attempts_name_at', 'login_attempts', ['name', 'at'])
    op.create_index('ix_login_attempts_client_at', 'login_attempts', ['client', 'at'])
    with op.batch_alter_table('findings') as batch:
        batch.add_column(sa.Column('disposition', sa.String(length=40), nullable=True))
        batch.add_column(sa.Column('severity', sa.String(length=20), nullable=True))
        batch.add_column(sa.Column('notes', sa.Text(), nullable=True))
    op.create_table('signoffs',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('flight_id', sa.Integer(), nullable=False),
    sa.Column('signed_by', sa.String(length=80), nullable=False),
    sa.Column('statement', sa.Text(), nullable=False),
    sa.Column('at', sa.DateTime(timezone=True), nullable=False),
    sa.ForeignKeyConstraint(['flight_id'], ['flights.id'], ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id')
    )
    op.create_index('ix_signoffs_flight_id', 'signoffs', ['flight_id'])
    op.create_table('second_opinions',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('flight_id', sa.Integer(), nullable=False),
    sa.Column('finding_id', sa.Integer(), nullable=True),
    sa.Column('target', sa.JSON(), nullable=False),
    sa.Column('requested_by', sa.String(length=80), nullable=False),
    sa.Column('summary', sa.Text(), nullable=False),
    sa.Column('at', sa.DateTime(timezone=True), nullable=False),
    sa.ForeignKeyConstraint(['flight_id'], ['flights.id'], ondelete='CASCADE'),
    sa.ForeignKeyConstraint(['finding_id'], ['findings.id'], ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id')
    )
    op.create_index('ix_second_opinions_flight_id', 'second_opinions', ['flight_id'])
    op.create_index('ix_second_opinions_finding_id', 'second_opinions', ['finding_id'])
    op.create_table('second_opinion_verdicts',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('opinion_id', sa.Integer(), nullable=False),
    sa.Column('detector', sa.String(length=80), nullable=False),
    sa.Column('params', sa.JSON(), nullable=False),
    sa.Column('frame_index', sa.Integer(), nullable=False),
    sa.Column('found', sa.Boolean(), nullable=False),
    sa.Column('confidence', sa.Float(), nullable=True),
    sa.Column('evidence', sa.JSON(), nullable=False),
    sa.Column('evidence_jpeg', sa.LargeBinary(), nullable=False),
    sa.ForeignKeyConstraint(['opinion_id'], ['second_opinions.id'], ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id')
    )
    op.create_index('ix_second_opinion_verdicts_opinion_id', 'second_opinion_verdicts', ['opinion_id'])
    dialect = op.get_bind().dialect.name
    if dialect == 'sqlite':
        op.execute(_SQLITE_TRIGGER)
    elif dialect == 'postgresql':
        op.execute(_POSTGRES_FUNCTION)
        op.execute(_POSTGRES_TRIGGER)


def downgrade() -> None:
    dialect = op.get_bind().dialect.name
    if dialect == 'sqlite':
        op.execute('DROP TRIGGER IF EXISTS review_events_append_only')
    elif dialect == 'postgresql':
        op.execute('DROP TRIGGER IF EXISTS review_events_append_only ON review_events')
        op.execute('DROP FUNCTION IF EXISTS review_events_append_only()')
    op.drop_index('ix_second_opinion_verdicts_opinion_id', table_name='second_opinion_verdicts')
    op.drop_table('second_opinion_verdicts')
    op.drop_index('ix_second_opinions_finding_id', table_name='second_opinions')
    op.drop_index('ix_second_opinions_flight_id', table_name='second_opinions')
    op.drop_table('second_opinions')
    op.drop_index('ix_signoffs_flight_id', table_name='signoffs')
    op.drop_table('signoffs')
    with op.batch_alter_table('findings') as batch:
        batch.drop_column('notes')
        batch.drop_column('severity')
        batch.drop_column('disposition')
    op.drop_index('ix_login_attempts_client_at', table_name='login_attempts')
    op.drop_index('ix_login_attempts_name_at', table_name='login_attempts')
    op.drop_table('login_attempts')
    op.drop_index('ix_auth_sessions_user_id', table_name='auth_sessions')
    op.drop_table('auth_sessions')
    op.drop_table('users')
