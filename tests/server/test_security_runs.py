"""A later run never silently replaces reviewed, signed-off results; the review trail survives every path.

Reproduces the review's findings: an inspector's run with min_confidence 0.99 replaced the flight's findings and
report (0 findings) while the lead's sign-off stood; a live merge deleted a finding's review events. Each test runs
on SQLite and, with IIW_TEST_DATABASE_URL, on PostgreSQL.
"""

from __future__ import annotations

import pytest
from sqlalchemy import delete, func, select
from sqlalchemy.exc import DBAPIError

from iiw.server.db import make_engine, session_factory, transaction
from iiw.server.models import Finding, ReviewEvent
from iiw.server.reviews.carry import retire_merged_findings
from iiw.server.reviews.service import update_review
from tests.support import account_name, api_client, wait_for

STRICT = {"detector": "baseline", "params": {"min_confidence": 0.99}}


def _findings(client, flight_id, **query) -> list[dict]:
    response = client.get(f"/api/flights/{flight_id}/findings", params=query)
    assert response.status_code == 200, response.text
    return response.json()


def _review_all(client, flight_id) -> list[dict]:
    """Confirm the first finding with notes and a severity, dismiss the rest."""
    for number, finding in enumerate(_findings(client, flight_id, sort="id")):
        body = {"version": finding["version"], "disposition": "false_alarm"}
        if number == 0:
            body = {"version": finding["version"], "disposition": "confirmed_crack", "severity": "major", "notes": "x"}
        assert client.patch(f"/api/findings/{finding['id']}/review", json=body).status_code == 200
    return _findings(client, flight_id, sort="id")


def _run_to_completion(client, flight_id, body) -> int:
    started = client.post(f"/api/flights/{flight_id}/runs", json=body)
    assert started.status_code == 202, started.text
    number = started.json()["number"]
    wait_for(
        lambda: client.get(f"/api/flights/{flight_id}/runs/{number}").json()["status"] != "running",
        timeout_s=120,
        what=f"run {number}",
    )
    assert client.get(f"/api/flights/{flight_id}/runs/{number}").json()["status"] == "complete"
    return number


def test_an_inspectors_run_is_a_candidate_until_a_lead_promotes_it_and_sign_off_shows_the_change(own_flight):
    settings, flight_id = own_flight
    with api_client(settings, role="inspector") as inspector, api_client(settings, role="lead") as lead:
        assert _findings(inspector, flight_id), "the tiny flight needs a finding to review"
        assert lead.post(f"/api/flights/{flight_id}/signoffs", json={}).status_code == 409  # nothing reviewed yet
        reviewed = _review_all(inspector, flight_id)
        signed = lead.post(f"/api/flights/{flight_id}/signoffs", json={"statement": "accepted"})
        assert signed.status_code == 201 and signed.json()["run"] == 1 and signed.json()["changed"] is False

        refused = inspector.post(f"/api/flights/{flight_id}/runs", json=STRICT | {"promote": True})
        assert refused.status_code == 403 and "lead" in refused.json()["detail"]
        candidate = _run_to_completion(inspector, flight_id, STRICT)
        assert inspector.get(f"/api/flights/{flight_id}/runs/{candidate}").json()["reported"] is False
        assert _findings(inspector, flight_id, run=candidate) == []
        # The flight still reports run 1: same findings, same reviews; the sign-off still holds.
        assert [(f["id"], f["disposition"]) for f in _findings(inspector, flight_id, sort="id")] == [
            (f["id"], f["disposition"]) for f in reviewed
        ]
        report = inspector.get(f"/api/flights/{flight_id}/report.json").json()
        assert len(report["findings"]) == len(reviewed) and report["signoff"]["changed"] is False

        assert inspector.post(f"/api/flights/{flight_id}/runs/{candidate}/promote").status_code == 403
        promoted = lead.post(f"/api/flights/{flight_id}/runs/{candidate}/promote")
        assert promoted.status_code == 200, promoted.text
        assert promoted.json() | {"run": None} == {
            "run": None,
            "previous": 1,
            "carried": 0,
            # Every finding of run 1 is not found again, the weak ones nobody listed or reviewed included.
            "not_found_again": len(_findings(lead, flight_id, run=1, all=True)),
        }
        # Run 2 found nothing: run 1's findings stay listed as not found again, with their reviews.
        after = _findings(lead, flight_id, sort="id")
        assert [(f["id"], f["disposition"], f["notes"], f["run"]) for f in after] == [
            (f["id"], f["disposition"], f["notes"], 1) for f in reviewed
        ]
        assert {f["not_found_again_in"] for f in after} == {candidate}
        history = lead.get(f"/api/findings/{reviewed[0]['id']}/history").json()
        assert history[-1]["field"] == "not_found_again" and history[-1]["actor"] == account_name("lead")

        status = lead.get(f"/api/flights/{flight_id}/signoffs").json()[-1]
        assert status["run"] == 1 and status["changed"] is True and status["signed_state"] != status["current_state"]
        report = lead.get(f"/api/flights/{flight_id}/report.json").json()
        assert report["reported_run"] == candidate and report["signoff"]["changed"] is True
        assert b"CHANGED SINCE SIGN-OFF" in _pdf_text(lead.get(f"/api/flights/{flight_id}/report.pdf").content)


def _pdf_text(pdf: bytes) -> bytes:
    import io

    from pypdf import PdfReader

    return "".join(page.extract_text() for page in PdfReader(io.BytesIO(pdf)).pages).encode()


def test_promoting_an_equal_run_carries_every_review_over_with_its_history(own_flight):
    settings, flight_id = own_flight
    with api_client(settings, role="lead") as lead:
        reviewed = _review_all(lead, flight_id)
        signed = lead.post(f"/api/flights/{flight_id}/signoffs", json={}).json()
        run = _run_to_completion(lead, flight_id, {"promote": True})  # the ingest's chain and detector again
        # The run is marked complete, then promoted in its own transaction: wait for the promotion to land.
        wait_for(
            lambda: lead.get(f"/api/flights/{flight_id}/runs/{run}").json()["reported"] is True,
            timeout_s=60,
            what=f"run {run} to be promoted",
        )
        after = _findings(lead, flight_id, sort="id")
        # The same defects, found again as new rows of run 2, carry the reviews one to one.
        assert len(after) == len(reviewed) and {f["run"] for f in after} == {run}
        assert [(f["disposition"], f["severity"], f["notes"]) for f in after] == [
            (f["disposition"], f["severity"], f["notes"]) for f in reviewed
        ]
        first = lead.get(f"/api/findings/{after[0]['id']}/history").json()
        assert (
            first[0]["field"] == "carried_over"
            and first[0]["after"] == f"carried over from F{reviewed[0]['id']} of run 1"
        )
        assert {"disposition", "severity", "notes", "status"} <= {e["field"] for e in first}
        # The reviews are the same, but the run they belong to is not what was signed.
        status = lead.get(f"/api/flights/{flight_id}/signoffs").json()[-1]
        assert status["signed_state"] == signed["signed_state"] and status["changed"] is True
        assert lead.post(f"/api/flights/{flight_id}/runs/{run}/promote").status_code == 422  # already reported


def test_a_review_after_sign_off_shows_changed_since_sign_off(own_flight):
    settings, flight_id = own_flight
    with api_client(settings, role="lead") as lead:
        reviewed = _review_all(lead, flight_id)
        assert lead.post(f"/api/flights/{flight_id}/signoffs", json={}).status_code == 201
        body = {"version": reviewed[0]["version"], "notes": "changed after sign-off"}
        assert lead.patch(f"/api/findings/{reviewed[0]['id']}/review", json=body).status_code == 200
        assert lead.get(f"/api/flights/{flight_id}/report.json").json()["signoff"]["changed"] is True


def test_a_merged_findings_review_history_is_archived_never_deleted(own_flight):
    settings, flight_id = own_flight
    engine = make_engine(settings.resolved_database_url)
    factory = session_factory(engine)
    try:
        with factory() as session:
            ids = sorted(session.scalars(select(Finding.id).where(Finding.flight_id == flight_id)))
        assert len(ids) >= 2, "the tiny flight needs two findings"
        reviewed, plain = ids[0], ids[1]
        with transaction(factory) as session:
            changes = {"disposition": "confirmed_crack"}
            update_review(session, finding_id=reviewed, expected_version=1, actor="ann", changes=changes)
        # The database itself refuses to let the history go with its finding.
        with pytest.raises(DBAPIError, match="append-only"), transaction(factory) as session:
            session.execute(delete(Finding).where(Finding.id == reviewed))
        with transaction(factory) as session:
            retire_merged_findings(session, [reviewed, plain])
        with factory() as session:
            assert session.get(Finding, plain) is None
            kept = session.get(Finding, reviewed)
            assert kept is not None and kept.archived_at is not None and kept.detections == []
            events = session.scalar(select(func.count()).where(ReviewEvent.finding_id == reviewed))
            assert events == 2  # disposition and status
    finally:
        engine.dispose()
    with api_client(settings, role="viewer") as viewer:
        assert reviewed not in {f["id"] for f in _findings(viewer, flight_id, all="true")}
        assert len(viewer.get(f"/api/findings/{reviewed}/history").json()) == 2
