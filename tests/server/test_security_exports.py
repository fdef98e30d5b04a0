"""Exports and the lower items: CSV cells no spreadsheet runs, download names any flight name survives, flight
references that cannot hide a flight, NaN regions, duplicate uploads, and the headers of every answer."""

from __future__ import annotations

import csv
import io
import tarfile
from urllib.parse import unquote

import pytest

from iiw.server.db import transaction
from iiw.server.exports import neutralised
from iiw.server.models import Flight
from tests.support import TEST_PASSWORD, api_client, ensure_user, ingest_into


def _rename(client, flight_id: int, name: str) -> None:
    with transaction(client.app.state.session_factory) as session:
        session.get(Flight, flight_id).name = name


@pytest.mark.parametrize("cell", ['=HYPERLINK("http://x")', "+1", "-2+3", "@SUM(A1)", "\tx", "\rx"])
def test_a_formula_cell_is_neutralised(cell):
    assert neutralised(cell) == "'" + cell
    assert neutralised(-0.25) == -0.25 and neutralised("plain") == "plain" and neutralised(None) == ""


def test_notes_and_user_names_land_in_the_report_as_text(own_flight):
    settings, flight_id = own_flight
    with api_client(settings, role="admin") as admin:
        ensure_user(admin.app, name="=cmd|' /C calc'!A0", role="inspector")
        finding = admin.get(f"/api/flights/{flight_id}/findings").json()[0]
        admin.cookies.clear()
        signed = admin.post("/api/auth/login", json={"name": "=cmd|' /C calc'!A0", "password": TEST_PASSWORD})
        admin.headers["X-CSRF-Token"] = signed.json()["csrf_token"]
        detail = admin.get(f"/api/findings/{finding['id']}").json()
        reviewed = admin.patch(
            f"/api/findings/{finding['id']}/review", json={"version": detail["version"], "notes": "=1+1"}
        )
        assert reviewed.status_code == 200, reviewed.text
        rows = list(csv.DictReader(io.StringIO(admin.get(f"/api/flights/{flight_id}/report.csv").text)))
        row = next(r for r in rows if r["id"] == str(finding["id"]))
        assert row["notes"] == "'=1+1" and row["reviewed_by"] == "'=cmd|' /C calc'!A0"
        exported = admin.get(f"/api/flights/{flight_id}/findings.csv").text
        cells = [cell for line in csv.reader(io.StringIO(exported)) for cell in line]
        assert not any(cell.startswith(("=", "+", "@")) for cell in cells)


@pytest.mark.parametrize("path", ["report.csv", "report.json", "report.pdf", "findings.csv", "findings.json"])
@pytest.mark.slow
def test_any_flight_name_survives_as_a_download_name(own_flight, path):
    settings, flight_id = own_flight
    name = 'A320 — wing "left"\r\nX-Injected: yes'
    with api_client(settings, role="viewer") as client:
        _rename(client, flight_id, name)
        answer = client.get(f"/api/flights/{flight_id}/{path}")
        assert answer.status_code == 200 and "x-injected" not in answer.headers
        disposition = answer.headers["content-disposition"]
        fallback = disposition.split('filename="')[1].split('"')[0]
        assert fallback.isascii() and "\r" not in fallback and "\\" not in fallback
        encoded = disposition.split("filename*=UTF-8''")[1]
        assert unquote(encoded) == f'A320 — wing "left"X-Injected: yes-{path}'  # control characters dropped


@pytest.mark.slow
def test_a_flight_named_like_another_flights_id_does_not_hide_it(own_flight, sample_recording):
    settings, first = own_flight
    second = ingest_into(settings, sample_recording)
    with api_client(settings, role="viewer") as client:
        _rename(client, first, str(second))  # flight `first` is now named "2" (the id of `second`)
        assert client.get(f"/api/flights/{second}").json()["id"] == second  # digits are always an id
        assert client.get(f"/api/flights/{first}").json()["name"] == str(second)


def test_a_region_with_nan_is_refused(own_flight):
    settings, flight_id = own_flight
    with api_client(settings, role="inspector") as client:
        answer = client.post(
            f"/api/flights/{flight_id}/second-opinions",
            content=b'{"center": [NaN, 0, 0], "radius_m": 0.02}',
            headers={"Content-Type": "application/json"},
        )
        assert answer.status_code == 422


def test_the_same_recording_uploaded_twice_is_refused(migrated_settings, tiny_recording):
    archive = io.BytesIO()
    with tarfile.open(fileobj=archive, mode="w:gz") as tar:
        tar.add(tiny_recording, arcname=tiny_recording.name)
    with api_client(migrated_settings, role="lead") as lead:
        first = lead.post("/api/uploads", content=archive.getvalue())
        assert first.status_code == 201, first.text
        again = lead.post("/api/uploads", content=archive.getvalue())
        assert again.status_code == 409 and f"flight {first.json()['flight_id']}" in again.json()["detail"]
        forced = lead.post("/api/uploads?allow_duplicate=true", content=archive.getvalue())
        assert forced.status_code == 201


@pytest.mark.parametrize("path", ["/", "/login", "/api/health", "/static/style.css", "/api/auth/me"])
def test_every_answer_says_nosniff_and_may_not_be_framed(migrated_settings, path):
    with api_client(migrated_settings, role=None) as client:
        answer = client.get(path)
        assert answer.headers["x-content-type-options"] == "nosniff"
        assert "frame-ancestors 'none'" in answer.headers["content-security-policy"]
        assert "script-src 'self';" in answer.headers["content-security-policy"]
