"""Many inspectors review one finding at once, on SQLite and PostgreSQL: concurrent writers (threads, each with its
own session and connection) go through the review service, and no update is lost.

Each writer does a read-modify-write of the finding's notes (appending its own line), retrying on Conflict as the
console tells a person to. Without optimistic versioning two writers that read the same notes would both save, and
one line would vanish; with it, every line is in the final notes and each save is one version and one history event.
"""

from __future__ import annotations

import threading

from sqlalchemy import select

from iiw.server.db import make_engine, session_factory, transaction
from iiw.server.errors import Conflict
from iiw.server.models import Finding, ReviewEvent
from iiw.server.reviews.service import update_review

WRITERS = 6
SAVES_PER_WRITER = 3
MAX_TRIES = 200


def test_concurrent_writers_on_one_finding_lose_no_update(own_flight):
    settings, flight_id = own_flight
    engine = make_engine(settings.resolved_database_url)
    factory = session_factory(engine)
    with factory() as session:
        finding_id = session.scalars(
            select(Finding.id).where(Finding.flight_id == flight_id).order_by(Finding.id)
        ).first()
        start_version = session.get(Finding, finding_id).version
    start = threading.Barrier(WRITERS)
    conflicts = [0] * WRITERS
    errors: list[BaseException] = []

    def writer(number: int) -> None:
        try:
            start.wait(timeout=60)
            for save in range(SAVES_PER_WRITER):
                line = f"writer {number} save {save}"
                for _ in range(MAX_TRIES):
                    with factory() as reader:
                        finding = reader.get(Finding, finding_id)
                        version, notes = finding.version, finding.notes
                    try:
                        with transaction(factory) as session:
                            update_review(
                                session,
                                finding_id=finding_id,
                                expected_version=version,
                                actor=f"inspector-{number}",
                                changes={"notes": f"{notes}\n{line}" if notes else line},
                            )
                        break
                    except Conflict:
                        conflicts[number] += 1
                else:
                    raise AssertionError(f"writer {number} never saved {line!r}")
        except BaseException as error:  # reported by the main thread
            errors.append(error)
            start.abort()

    threads = [threading.Thread(target=writer, args=(n,)) for n in range(WRITERS)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=300)
    assert not errors, errors
    assert sum(conflicts) > 0, "the writers never collided, so this run proved nothing about lost updates"

    with factory() as session:
        finding = session.get(Finding, finding_id)
        lines = finding.notes.split("\n")
        expected = {f"writer {n} save {s}" for n in range(WRITERS) for s in range(SAVES_PER_WRITER)}
        assert sorted(lines) == sorted(expected), "an update was lost or applied twice"
        # Each writer's own saves stay in its order.
        for n in range(WRITERS):
            mine = [line for line in lines if line.startswith(f"writer {n} ")]
            assert mine == [f"writer {n} save {s}" for s in range(SAVES_PER_WRITER)]
        assert finding.version == start_version + WRITERS * SAVES_PER_WRITER
        events = session.scalars(
            select(ReviewEvent).where(ReviewEvent.finding_id == finding_id).order_by(ReviewEvent.id)
        ).all()
        assert [e.field for e in events] == ["notes"] * len(expected)
        # The history chains: each event's before is the previous event's after.
        assert events[0].before is None
        assert all(later.before == earlier.after for earlier, later in zip(events, events[1:], strict=False))
        assert events[-1].after == finding.notes
        assert {e.actor for e in events} == {f"inspector-{n}" for n in range(WRITERS)}
    engine.dispose()


def test_a_stale_version_is_refused_and_writes_nothing(own_flight):
    settings, flight_id = own_flight
    engine = make_engine(settings.resolved_database_url)
    factory = session_factory(engine)
    with factory() as session:
        finding_id = session.scalars(select(Finding.id).where(Finding.flight_id == flight_id)).first()
        version = session.get(Finding, finding_id).version
    with transaction(factory) as session:
        update_review(
            session,
            finding_id=finding_id,
            expected_version=version,
            actor="a",
            changes={"disposition": "confirmed_crack"},
        )
    try:
        with transaction(factory) as session:
            update_review(
                session,
                finding_id=finding_id,
                expected_version=version,
                actor="b",
                changes={"disposition": "false_alarm"},
            )
    except Conflict as error:
        assert "reload it" in str(error)
    else:
        raise AssertionError("a save on a stale version went through")
    with factory() as session:
        finding = session.get(Finding, finding_id)
        assert (finding.disposition, finding.status, finding.version) == ("confirmed_crack", "confirmed", version + 1)
        actors = session.scalars(select(ReviewEvent.actor).where(ReviewEvent.finding_id == finding_id)).all()
        assert set(actors) == {"a"}
    engine.dispose()
