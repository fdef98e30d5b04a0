"""Rivets as entities: an ingest with the IIW detector stores the rivets it sees, localized in the world, and
the API lists them per flight and run and serves one with its sightings."""

from __future__ import annotations

import numpy as np
import pytest
from sqlalchemy import func, select

from iiw.pipelines.flight import PipelineChoice
from iiw.pipelines.sample import generate_flight
from iiw.server.db import make_engine, session_factory
from iiw.server.models import Rivet, RivetSighting
from tests.support import api_client, ingest_into


@pytest.fixture
def iiw_flight(migrated_settings, tiny_recording):
    flight_id = ingest_into(migrated_settings, tiny_recording, choice=PipelineChoice(detector="iiw"))
    engine = make_engine(migrated_settings.resolved_database_url)
    yield migrated_settings, flight_id, engine
    engine.dispose()


def test_ingest_stores_rivets_at_their_ground_truth_positions_and_the_api_serves_them(iiw_flight):
    settings, flight_id, engine = iiw_flight
    truth = np.array(
        [r["position"] for r in generate_flight(trajectory="line", seed=1, frames=3).ground_truth["rivets"]]
    )
    with session_factory(engine)() as session:
        stored = session.scalar(select(func.count(Rivet.id)).where(Rivet.flight_id == flight_id))
        sightings = session.scalar(select(func.count(RivetSighting.id)))
    assert stored >= 20 and sightings >= stored
    with api_client(settings) as client:
        response = client.get(f"/api/flights/{flight_id}/rivets")
        assert response.status_code == 200, response.text
        rivets = response.json()
        assert len(rivets) == stored
        placed = [r for r in rivets if r["x"] is not None]
        assert len(placed) >= 0.8 * len(rivets)
        # Most often seen first; every fused rivet within 10 mm (a third of the pitch) of a real one.
        counts = [r["observation_count"] for r in rivets]
        assert counts == sorted(counts, reverse=True) and counts[0] >= 2
        error = [np.linalg.norm(truth - [r["x"], r["y"], r["z"]], axis=1).min() for r in placed]
        assert np.median(error) < 0.005 and np.mean(np.array(error) < 0.010) >= 0.9, np.percentile(error, [50, 90])
        one = client.get(f"/api/flights/{flight_id}/rivets/{rivets[0]['id']}")
        assert one.status_code == 200 and one.json() == rivets[0]
        sighting = one.json()["sightings"][0]
        assert 0 <= sighting["u"] < 848 and 0 <= sighting["v"] < 480 and sighting["radius_px"] > 0
        assert client.get(f"/api/flights/{flight_id}/rivets/999999").status_code == 404
        assert client.get("/api/flights/999999/rivets").status_code == 404
        assert client.get(f"/api/flights/{flight_id}/rivets?run=7").status_code == 404


def test_a_baseline_ingest_has_no_rivets(own_flight):
    settings, flight_id = own_flight
    with api_client(settings) as client:
        response = client.get(f"/api/flights/{flight_id}/rivets")
        assert response.status_code == 200 and response.json() == []


def test_the_rivets_migration_goes_down_and_up_again(migrated_settings):
    from sqlalchemy import inspect

    from iiw.server.db import current_revision, downgrade, upgrade

    url = migrated_settings.resolved_database_url
    downgrade(url, "0002")
    engine = make_engine(url)
    assert current_revision(engine) == "0002"
    assert not {"rivets", "rivet_sightings"} & set(inspect(engine).get_table_names())
    engine.dispose()
    upgrade(url)
    engine = make_engine(url)
    columns = {c["name"] for c in inspect(engine).get_columns("rivet_sightings")}
    assert columns == {"id", "rivet_id", "frame_id", "u", "v", "radius_px", "x", "y", "z"}
    engine.dispose()
