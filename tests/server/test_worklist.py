"""The flight list as a worklist: per flight its unreviewed, follow-up and critical counts, its sign-off state
(signed off, and changed since), and when it was recorded; on a sample flight ingested into this module's own
database."""

from __future__ import annotations

from datetime import UTC, datetime

import pytest

from iiw.server.config import Settings
from iiw.server.db import make_engine, session_factory, transaction, upgrade
from iiw.server.flights.worklist import recorded_at
from iiw.server.models import Flight, Frame
from tests.support import account_name, api_client, ingest_into


@pytest.fixture(scope="module")
def worklist(tmp_path_factory, sample_recording, module_database_url):
    upgrade(module_database_url)
    settings = Settings(
        data_dir=tmp_path_factory.mktemp("worklist") / "data", database_url=module_database_url, viser_port=8590
    )
    return settings, ingest_into(settings, sample_recording)


def listed(client, flight_id):
    return next(f for f in client.get("/api/flights").json() if f["id"] == flight_id)


def test_the_worklist_counts_what_is_left_to_review_and_follows_the_sign_off(worklist):
    settings, flight_id = worklist
    with api_client(settings, role="inspector") as inspector, api_client(settings, role="lead") as lead:
        findings = inspector.get(f"/api/flights/{flight_id}/findings", params={"sort": "id"}).json()
        assert len(findings) >= 4, "the sample flight has findings to review"
        before = listed(inspector, flight_id)
        assert before["review"] == {
            "findings": len(findings),
            "unreviewed": len(findings),
            "follow_up": 0,
            "critical": 0,
        }
        assert before["signoff"] == {"state": "not signed off", "signed_by": None, "at": None}

        # One follow-up, one critical confirmed crack, the rest false alarms but the last, left unreviewed.
        reviews = [{"disposition": "needs_ndi"}, {"disposition": "confirmed_crack", "severity": "critical"}]
        reviews += [{"disposition": "false_alarm"}] * (len(findings) - 3)
        for finding, review in zip(findings, reviews, strict=False):
            body = {"version": finding["version"], **review}
            assert inspector.patch(f"/api/findings/{finding['id']}/review", json=body).status_code == 200
        assert listed(inspector, flight_id)["review"] == {
            "findings": len(findings),
            "unreviewed": 1,
            "follow_up": 1,
            "critical": 1,
        }

        last = inspector.get(f"/api/findings/{findings[-1]['id']}").json()
        body = {"version": last["version"], "disposition": "scratch"}
        assert inspector.patch(f"/api/findings/{last['id']}/review", json=body).status_code == 200
        assert lead.post(f"/api/flights/{flight_id}/signoffs", json={"statement": "accepted"}).status_code == 201
        signed = listed(inspector, flight_id)
        assert signed["review"]["unreviewed"] == 0
        assert (signed["signoff"]["state"], signed["signoff"]["signed_by"]) == ("signed off", account_name("lead"))

        last = inspector.get(f"/api/findings/{last['id']}").json()
        body = {"version": last["version"], "severity": "minor"}
        assert inspector.patch(f"/api/findings/{last['id']}/review", json=body).status_code == 200
        assert listed(inspector, flight_id)["signoff"]["state"] == "changed since sign-off"


def test_a_flight_is_dated_by_its_recording_when_its_clock_is_a_calendar_time(worklist):
    settings, flight_id = worklist
    engine = make_engine(settings.resolved_database_url)
    try:
        with transaction(session_factory(engine)) as session:
            flight = session.get_one(Flight, flight_id)
            first = min(flight.frames, key=lambda f: f.index)
            own_clock = first.timestamp
            # The sample's clock starts near zero: no date, so the ingest's is shown, and labelled so.
            assert recorded_at(session, flight=flight) == (flight.created_at, "ingest")
            first.timestamp = 1305031453.36  # a TUM RGB-D frame's time: 2011-05-10 12:44:13.36 UTC
            session.flush()
            at, source = recorded_at(session, flight=flight)
            assert source == "recording"
            assert at == datetime(2011, 5, 10, 12, 44, 13, 360000, tzinfo=UTC)
        with api_client(settings, role="viewer") as viewer:
            item = listed(viewer, flight_id)
            assert (item["recorded_at"][:19], item["recorded_from"]) == ("2011-05-10T12:44:13", "recording")
            detail = viewer.get(f"/api/flights/{flight_id}").json()
            assert (detail["recorded_at"], detail["recorded_from"]) == (item["recorded_at"], "recording")
    finally:
        with transaction(session_factory(engine)) as session:
            frame = session.query(Frame).filter_by(flight_id=flight_id, index=first.index).one()
            frame.timestamp = own_clock
        engine.dispose()


def test_a_viewer_may_preview_enhancement_but_not_save_it(worklist):
    settings, flight_id = worklist
    chain = {"chain": [{"name": "clahe", "params": {}}]}
    with api_client(settings, role="viewer") as viewer:
        preview = viewer.post(f"/api/flights/{flight_id}/frames/0/preview", json=chain)
        assert preview.status_code == 200, preview.text
        assert preview.content[:2] == b"\xff\xd8"  # a JPEG
        assert viewer.put(f"/api/flights/{flight_id}/default-chain", json=chain).status_code == 403
