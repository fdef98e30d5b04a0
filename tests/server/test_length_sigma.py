"""A crack's length uncertainty (the spread of its views' lengths) stored, migrated, served and exported, on
hand-built flights whose per-view lengths are known, on SQLite and PostgreSQL."""

from __future__ import annotations

import csv
import io
from datetime import UTC, datetime

import pytest
from sqlalchemy import inspect, text

from iiw.server.db import downgrade, make_engine, session_factory, transaction, upgrade
from iiw.server.models import Structure
from tests.server.hand_built import add_flight, crack_seen, store_views
from tests.support import api_client

# Seven views of one 50 mm crack (ends a little off each way) and one view of another, 0.5 m away.
SEVEN_LENGTHS_M = [0.046, 0.054, 0.049, 0.051, 0.048, 0.052, 0.050]
# Median 50 mm; absolute deviations 4, 4, 1, 1, 2, 2, 0 mm, so their median (MAD) is 2 mm and the robust
# standard deviation 1.4826 * 2 mm (above the 3 % floor, 1.5 mm); all seven lie within 3 sigma of 50 mm.
EXPECTED_SIGMA_MM = 1.4826 * 2.0


@pytest.fixture
def measured(migrated_settings):
    """(settings, flight id, {length_mm: finding id}) of a hand-built flight: the 50 mm crack seen seven times and
    a 30 mm crack seen once."""
    engine = make_engine(migrated_settings.resolved_database_url)
    with transaction(session_factory(engine)) as session:
        structure = Structure(kind="panel", identifier="sigma")
        flight, run = add_flight(
            session, name="sigma-flight", structure=structure, created_at=datetime(2026, 1, 5, tzinfo=UTC), frames=7
        )
        views = [[crack_seen(0.0005 * k, length_m=length)] for k, length in enumerate(SEVEN_LENGTHS_M)]
        views[0].append(crack_seen(0.5, length_m=0.030))
        findings = store_views(session, flight=flight, run=run, views=views)
        ids = {round(f.length_mm): f.id for f in findings}
        flight_id = flight.id
    engine.dispose()
    assert sorted(ids) == [30, 50]
    return migrated_settings, flight_id, ids


def test_the_spread_of_the_views_lengths_is_stored_and_served_as_the_lengths_sigma(measured):
    settings, flight_id, ids = measured
    with api_client(settings, role="viewer") as client:
        crack = client.get(f"/api/findings/{ids[50]}").json()
        assert crack["length_mm"] == pytest.approx(50.0)
        assert crack["length_sigma_mm"] == pytest.approx(EXPECTED_SIGMA_MM)
        # One view has no spread to tell its uncertainty by.
        assert client.get(f"/api/findings/{ids[30]}").json()["length_sigma_mm"] is None
        listed = {f["id"]: f for f in client.get(f"/api/flights/{flight_id}/findings").json()}
        assert listed[ids[50]]["length_sigma_mm"] == pytest.approx(EXPECTED_SIGMA_MM)
        exported = {f["id"]: f for f in client.get(f"/api/flights/{flight_id}/findings.json").json()["findings"]}
        assert exported[ids[50]]["length_sigma_mm"] == pytest.approx(EXPECTED_SIGMA_MM, abs=0.005)
        assert exported[ids[30]]["length_sigma_mm"] is None
        rows = {
            int(r["id"]): r
            for r in csv.DictReader(io.StringIO(client.get(f"/api/flights/{flight_id}/findings.csv").text))
        }
    assert float(rows[ids[50]]["length_sigma_mm"]) == pytest.approx(EXPECTED_SIGMA_MM, abs=0.005)
    assert rows[ids[30]]["length_sigma_mm"] == ""


def test_0013_adds_an_empty_length_sigma_to_existing_findings_and_takes_it_away(database_url):
    upgrade(database_url, "0012_domain_check")
    engine = make_engine(database_url)
    now = "2026-12-20 00:00:00"
    with engine.begin() as connection:
        connection.execute(
            text(f"INSERT INTO structures (id, kind, identifier, created_at) VALUES (1, 'a', 'b', '{now}')")
        )
        connection.execute(
            text(
                "INSERT INTO flights (id, name, structure_id, source_path, source_format, status, frame_count, "
                "artefact_dir, pipeline, fusion_gate_m, created_at, dropped_frames, reported_run) VALUES "
                f"(1, 'f', 1, 'p', 'native', 'complete', 0, 'd', '{{}}', 0.15, '{now}', 0, 1)"
            )
        )
        connection.execute(
            text(
                "INSERT INTO processing_runs (id, flight_id, number, status, pipeline, frame_count, frames_done, "
                f"created_at) VALUES (1, 1, 1, 'complete', '{{}}', 0, 0, '{now}')"
            )
        )
        connection.execute(
            text(
                "INSERT INTO findings (id, flight_id, run_id, kind, x, y, z, length_mm, confidence, "
                "observation_count, status, version, created_at, updated_at) VALUES "
                f"(1, 1, 1, 'crack', 0, 0, 1, 42.0, 0.9, 3, 'new', 1, '{now}', '{now}')"
            )
        )
    upgrade(database_url, "0013_length_sigma")
    with engine.begin() as connection:
        # Stored before the spread was kept: its length stays, its uncertainty is unknown.
        assert tuple(connection.execute(text("SELECT length_mm, length_sigma_mm FROM findings")).one()) == (42.0, None)
        connection.execute(text("UPDATE findings SET length_sigma_mm = 1.5"))
    downgrade(database_url, "0012_domain_check")
    assert "length_sigma_mm" not in {c["name"] for c in inspect(engine).get_columns("findings")}
    with engine.connect() as connection:
        assert connection.scalar(text("SELECT length_mm FROM findings")) == 42.0
    engine.dispose()
