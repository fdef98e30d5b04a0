"""An office-like recording on a calendar clock (tests/office_flight.py), through the whole ingest: the flight, the
worklist and every report format say it is out of domain, and it is dated by its own clock, not the ingest's.
Needs no shared data (the TUM recording's own test, in test_domain_check.py, does)."""

from __future__ import annotations

import csv
import io

import pytest
from pypdf import PdfReader

from iiw.server.config import Settings
from iiw.server.db import upgrade
from tests.office_flight import TUM_DATE, write_office_recording
from tests.support import api_client, ingest_into

WARNING = "does not look like a structure surface the detectors were built for"


@pytest.mark.slow
def test_an_office_like_recording_is_out_of_domain_everywhere_and_dated_by_its_clock(database_url, tmp_path):
    upgrade(database_url)
    settings = Settings(data_dir=tmp_path / "data", database_url=database_url)
    flight_id = ingest_into(settings, write_office_recording(tmp_path / "office", frames=3))
    with api_client(settings, role="viewer") as viewer:
        flight = viewer.get(f"/api/flights/{flight_id}").json()
        listed = next(f for f in viewer.get("/api/flights").json() if f["id"] == flight_id)
        report = viewer.get(f"/api/flights/{flight_id}/report.json").json()
        pdf = viewer.get(f"/api/flights/{flight_id}/report.pdf")
        table = csv.DictReader(io.StringIO(viewer.get(f"/api/flights/{flight_id}/report.csv").text))
        csv_rows = list(table)
    # Each frame shows the desk's two surfaces: none lies on one surface.
    check = flight["domain_check"]
    assert (check["in_domain"], check["frames_checked"], check["frames_on_surface"]) == (False, 3, 0)
    assert listed["domain_check"] == check and report["flight"]["domain_check"] == check
    assert report["header"]["out_of_domain"] is True
    # Every CSV row is led by the header's columns, the warning among them.
    assert "out_of_domain" in (table.fieldnames or []) and all(row["out_of_domain"] == "True" for row in csv_rows)
    assert (flight["recorded_from"], listed["recorded_from"]) == ("recording", "recording")
    assert flight["recorded_at"].startswith(TUM_DATE.strftime("%Y-%m-%dT%H:%M:%S"))
    assert pdf.status_code == 200
    text = " ".join(" ".join(page.extract_text() for page in PdfReader(io.BytesIO(pdf.content)).pages).split())
    assert f"{WARNING}: 0 of 3 frames show one smooth surface" in text
