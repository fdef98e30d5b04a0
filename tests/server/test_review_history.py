"""The review history is append-only in the database itself (migrations 0005 and 0007), on SQLite and PostgreSQL:
whatever client connects, an event cannot be changed or deleted; it goes only with its finding."""

from __future__ import annotations

import pytest
from sqlalchemy import select, text
from sqlalchemy.exc import DBAPIError

from iiw.server.db import make_engine, session_factory, transaction
from iiw.server.models import Finding, ReviewEvent
from tests.conftest import DATABASES


@pytest.fixture
def history(own_flight):
    """(engine, flight_id, finding ids): two findings of a fresh flight with two review events each."""
    settings, flight_id = own_flight
    engine = make_engine(settings.resolved_database_url)
    factory = session_factory(engine)
    with transaction(factory) as session:
        findings = session.scalars(
            select(Finding).where(Finding.flight_id == flight_id).order_by(Finding.id).limit(2)
        ).all()
        assert len(findings) == 2, "the tiny sample flight has at least two findings"
        for finding in findings:
            session.add_all(
                [
                    ReviewEvent(
                        finding_id=finding.id, actor="inspector-a", field="status", before="new", after="confirmed"
                    ),
                    ReviewEvent(finding_id=finding.id, actor="inspector-b", field="notes", before=None, after="seen"),
                ]
            )
        ids = [finding.id for finding in findings]
    yield engine, flight_id, ids
    engine.dispose()


def events(engine) -> list[tuple]:
    with engine.connect() as connection:
        return connection.execute(
            text("SELECT finding_id, actor, field, before, after FROM review_events ORDER BY id")
        ).all()


REWRITES = [
    "UPDATE review_events SET after = 'false-alarm'",
    "UPDATE review_events SET actor = 'someone-else' WHERE field = 'status'",
    "DELETE FROM review_events",
    "DELETE FROM review_events WHERE actor = 'inspector-b'",
]


def test_no_client_can_rewrite_or_remove_an_event(history):
    engine, _, _ = history
    before = events(engine)
    assert len(before) == 4
    for statement in REWRITES:
        with pytest.raises(DBAPIError, match="append-only"):
            with engine.begin() as connection:
                connection.execute(text(statement))
        assert events(engine) == before, statement


@pytest.mark.parametrize("database_backend", [p for p in DATABASES if p != "sqlite"], indirect=True)
def test_truncate_is_refused_on_postgresql(history):
    engine, _, _ = history
    with pytest.raises(DBAPIError, match="append-only"):
        with engine.begin() as connection:
            connection.execute(text("TRUNCATE review_events CASCADE"))
    assert len(events(engine)) == 4


def test_the_orm_cannot_change_an_event_either(history):
    """The review service refuses an ORM update before it reaches the database; the database refuses the rest."""
    import iiw.server.reviews.service  # noqa: F401  (registers the ORM guard, as the app does)
    from iiw.server.errors import BadInput

    engine, _, _ = history
    with pytest.raises(BadInput, match="append-only"):
        with transaction(session_factory(engine)) as session:
            event = session.scalars(select(ReviewEvent).limit(1)).one()
            event.after = "rewritten"
    with pytest.raises(DBAPIError, match="append-only"):
        with transaction(session_factory(engine)) as session:
            session.delete(session.scalars(select(ReviewEvent).limit(1)).one())
    assert len(events(engine)) == 4


def test_appending_still_works(history):
    engine, _, (first, _) = history
    with transaction(session_factory(engine)) as session:
        session.add(ReviewEvent(finding_id=first, actor="lead", field="status", before="confirmed", after="signed"))
    assert len(events(engine)) == 5


def test_events_never_go_not_even_with_their_finding(history):
    """Deleting a reviewed finding, or its flight, would take its events through ON DELETE CASCADE: the database
    refuses (migration 0011), so a finding merged away is archived instead (server.reviews.carry)."""
    engine, flight_id, (first, second) = history
    before = events(engine)
    for statement, key in (
        ("DELETE FROM findings WHERE id = :id", first),
        ("DELETE FROM flights WHERE id = :id", flight_id),
    ):
        with pytest.raises(DBAPIError, match="append-only"), engine.begin() as connection:
            connection.execute(text(statement), {"id": key})
    assert events(engine) == before and {row[0] for row in before} == {first, second}
