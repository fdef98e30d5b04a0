"""Across inspections, through the API: two hand-built flights of one structure with known positions, lengths and
length uncertainties, so which finding is found again, which is not, which is new and how much each grew (with
its sigma) are known by hand; on SQLite and PostgreSQL."""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import UTC, datetime

import pytest

from iiw.server.db import make_engine, session_factory, transaction
from iiw.server.models import Structure
from tests.server.hand_built import add_finding, add_flight
from tests.support import api_client

WEAK = 0.1  # below the default reporting threshold, 0.5


@dataclass(frozen=True)
class Inspections:
    settings: object
    first: int  # flight ids: two years ago, last year, now; and another structure's flight of last year
    earlier: int
    later: int
    elsewhere: int
    ids: dict[str, int]  # finding ids by name


@pytest.fixture
def inspections(migrated_settings) -> Inspections:
    engine = make_engine(migrated_settings.resolved_database_url)
    ids = {}
    with transaction(session_factory(engine)) as session:
        wing = Structure(kind="aircraft", identifier="G-WING")
        first, first_run = add_flight(session, name="2024", structure=wing, created_at=datetime(2024, 6, 1, tzinfo=UTC))
        earlier, then = add_flight(session, name="2025", structure=wing, created_at=datetime(2025, 6, 1, tzinfo=UTC))
        later, now = add_flight(session, name="2026", structure=wing, created_at=datetime(2026, 6, 1, tzinfo=UTC))
        other = Structure(kind="aircraft", identifier="G-TAIL")
        elsewhere, elsewhere_run = add_flight(
            session, name="tail-2025", structure=other, created_at=datetime(2025, 6, 1, tzinfo=UTC)
        )
        add_finding(session, flight=first, run=first_run, x=5.0, length_mm=10.0, length_sigma_mm=1.0)
        add_finding(session, flight=elsewhere, run=elsewhere_run, x=0.0, length_mm=40.0, length_sigma_mm=1.0)

        def earlier_finding(name, **columns):
            ids[name] = add_finding(session, flight=earlier, run=then, **columns).id

        def later_finding(name, **columns):
            ids[name] = add_finding(session, flight=later, run=now, **columns).id

        # Confirmed, major, with notes; 2 mm off now and 6 mm longer, sigmas 1 and 2 mm: growth 6 +- sqrt(5) mm,
        # beyond two sigma (4.47 mm).
        earlier_finding(
            "grown_then",
            x=0.0,
            length_mm=40.0,
            length_sigma_mm=1.0,
            disposition="confirmed_crack",
            severity="major",
            notes="stop-drill at next check",
            status="confirmed",
        )
        later_finding("grown_now", x=0.002, length_mm=46.0, length_sigma_mm=2.0)
        # Also near it, 4 mm off: the crack is matched one-to-one, nearest first, so this one is new.
        later_finding("beside_now", x=-0.004, length_mm=12.0, length_sigma_mm=1.0)
        # 1 mm off and 1 mm longer, sigmas 1.5 and 1.5 mm: growth 1 +- 2.12 mm, within noise.
        earlier_finding("steady_then", x=0.3, length_mm=30.0, length_sigma_mm=1.5)
        later_finding("steady_now", x=0.301, length_mm=31.0, length_sigma_mm=1.5)
        # Sent for NDI last year; nothing within the 150 mm gate now (the nearest, 0.2 m away, is new).
        earlier_finding(
            "gone_then",
            x=0.6,
            length_mm=25.0,
            length_sigma_mm=1.0,
            disposition="needs_ndi",
            notes="eddy current",
            status="follow-up",
        )
        later_finding("far_now", x=0.8, length_mm=25.0, length_sigma_mm=1.0)
        # Seen faintly last year (weak, unreviewed), clearly now: found again, not new.
        earlier_finding("faint_then", x=1.2, length_mm=20.0, length_sigma_mm=1.0, confidence=WEAK)
        later_finding("clear_now", x=1.2, length_mm=21.0, length_sigma_mm=1.0)
        # One view last year (no sigma): 8 mm longer now, but with no uncertainty it is never significant.
        earlier_finding("single_then", x=1.5, length_mm=20.0, length_sigma_mm=None)
        later_finding("single_now", x=1.5, length_mm=28.0, length_sigma_mm=1.0)
        # Weak false alarms that came and went: in nobody's list, so in no row.
        earlier_finding("noise_then", x=2.0, length_mm=5.0, length_sigma_mm=1.0, confidence=WEAK)
        later_finding("noise_now", x=2.5, length_mm=5.0, length_sigma_mm=1.0, confidence=WEAK)
        flights = (first.id, earlier.id, later.id, elsewhere.id)
    engine.dispose()
    return Inspections(migrated_settings, *flights, ids)


def test_each_earlier_finding_is_a_row_found_again_or_not_with_its_review_and_its_growth(inspections):
    ids = inspections.ids
    with api_client(inspections.settings, role="viewer") as client:
        response = client.get(f"/api/flights/{inspections.later}/comparison")
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["gate_mm"] == pytest.approx(150.0)  # the flight's fusion gate
    assert body["earlier_flight"]["id"] == inspections.earlier
    assert [f["id"] for f in body["earlier_flights"]] == [inspections.earlier, inspections.first]
    pairs = [(r["change"], r["earlier"] and r["earlier"]["id"], r["later"] and r["later"]["id"]) for r in body["rows"]]
    assert pairs == [
        ("found again", ids["grown_then"], ids["grown_now"]),
        ("found again", ids["steady_then"], ids["steady_now"]),
        ("not found again", ids["gone_then"], None),
        ("found again", ids["faint_then"], ids["clear_now"]),
        ("found again", ids["single_then"], ids["single_now"]),
        ("new since", None, ids["beside_now"]),
        ("new since", None, ids["far_now"]),
    ]
    assert (body["found_again_count"], body["not_found_again_count"], body["new_count"]) == (4, 1, 2)
    assert body["significant_growth_count"] == 1
    grown, steady, gone, faint, single = body["rows"][:5]
    # The earlier finding carries its id, disposition, severity and notes.
    assert grown["earlier"]["disposition"] == "confirmed_crack" and grown["earlier"]["severity"] == "major"
    assert grown["earlier"]["notes"] == "stop-drill at next check"
    assert gone["earlier"]["disposition"] == "needs_ndi" and gone["earlier"]["notes"] == "eddy current"
    assert grown["distance_mm"] == pytest.approx(2.0)
    assert grown["growth_mm"] == pytest.approx(6.0)
    assert grown["growth_sigma_mm"] == pytest.approx(math.sqrt(1.0**2 + 2.0**2))
    assert grown["significant_growth"] is True
    assert steady["growth_mm"] == pytest.approx(1.0)
    assert steady["growth_sigma_mm"] == pytest.approx(math.sqrt(2 * 1.5**2))
    assert steady["significant_growth"] is False
    assert gone["growth_mm"] is None and gone["distance_mm"] is None
    assert faint["earlier"]["weak_evidence"] is True
    assert single["growth_mm"] == pytest.approx(8.0)
    assert single["growth_sigma_mm"] is None and single["significant_growth"] is False


def test_another_earlier_flight_can_be_chosen_but_no_other_structures_or_later_one(inspections):
    with api_client(inspections.settings, role="viewer") as client:
        first = client.get(f"/api/flights/{inspections.later}/comparison", params={"earlier": inspections.first})
        refused = [
            client.get(f"/api/flights/{inspections.later}/comparison", params={"earlier": flight})
            for flight in (inspections.elsewhere, inspections.later)
        ]
        backwards = client.get(f"/api/flights/{inspections.earlier}/comparison", params={"earlier": inspections.later})
        oldest = client.get(f"/api/flights/{inspections.first}/comparison").json()
        tight = client.get(f"/api/flights/{inspections.later}/comparison", params={"gate_mm": 1.5}).json()
        bad_gate = client.get(f"/api/flights/{inspections.later}/comparison", params={"gate_mm": 0})
    # Two years ago there was one crack, at x = 5 m: nothing now is near it, and every listed finding is new.
    rows = first.json()["rows"]
    assert rows[0]["change"] == "not found again" and rows[0]["earlier"]["length_mm"] == 10.0
    assert [r["change"] for r in rows[1:]] == ["new since"] * 6
    for response in [*refused, backwards]:
        assert response.status_code == 422 and "not an earlier complete flight" in response.json()["detail"]
    assert oldest["earlier_flight"] is None and oldest["rows"] == []
    # Within 1.5 mm only the finding 1 mm off and the two at the same place are found again.
    assert tight["gate_mm"] == 1.5 and tight["found_again_count"] == 3
    assert bad_gate.status_code == 422
