"""A 10,000-frame flight with 1,000 findings through the API: the findings list and the frame list a page at a time,
the frame timeline in brief, and the 3D scene's content within its point budget.

Expected values come from the flight's rows read back here and sorted in Python, or from the geometry
tests/large_flight.py laid out (timestamps, camera poses, which frames saw which finding)."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from sqlalchemy import delete, select

from iiw.server.api import MAX_PAGE, TOTAL_HEADER
from iiw.server.db import make_engine, session_factory, transaction
from iiw.server.models import Finding, Flight, Frame
from iiw.server.scene.reads import DEFAULT_MAX_POINTS, load_scene_content
from tests.large_flight import (
    CAMERA_TO_WORLD_ROTATION,
    DETECTIONS_PER_FINDING,
    LARGE_FINDINGS,
    LARGE_FRAMES,
    STANDOFF_M,
    camera_x,
    finding_frame,
    frame_timestamp,
    make_large_flight,
    migrated_large_flight,
)
from tests.support import api_client


@pytest.fixture(scope="module")
def large(module_database_url, tmp_path_factory):
    """(settings, LargeFlight): the 10,000-frame flight, once per module and backend."""
    return migrated_large_flight(module_database_url, tmp_path_factory.mktemp("large") / "data")


@pytest.fixture(scope="module")
def client(large):
    with api_client(large[0], role="viewer") as signed_in:
        yield signed_in


@pytest.fixture(scope="module")
def rows(large):
    """The flight's findings as (id, confidence, length_mm), straight from the database."""
    settings, flight = large
    engine = make_engine(settings.resolved_database_url)
    with session_factory(engine)() as session:
        found = session.execute(
            select(Finding.id, Finding.confidence, Finding.length_mm).where(Finding.flight_id == flight.flight_id)
        ).all()
    engine.dispose()
    return [tuple(row) for row in found]


def page_of(client, flight_id: int, **params) -> tuple[list[dict], int]:
    response = client.get(f"/api/flights/{flight_id}/findings", params=params)
    assert response.status_code == 200, response.text
    return response.json(), int(response.headers[TOTAL_HEADER])


def test_pages_of_the_queue_follow_one_another_in_confidence_order(large, client, rows):
    flight_id = large[1].flight_id
    expected = [i for i, _, _ in sorted(rows, key=lambda r: (-r[1], r[0]))]
    assert len(expected) == LARGE_FINDINGS
    seen = []
    for offset in range(0, LARGE_FINDINGS, 100):
        page, total = page_of(client, flight_id, limit=100, offset=offset)
        assert total == LARGE_FINDINGS and len(page) == 100
        seen += [f["id"] for f in page]
    assert seen == expected


def test_pages_by_length_and_the_last_partial_page(large, client, rows):
    flight_id = large[1].flight_id
    expected = [i for i, _, length in sorted(rows, key=lambda r: (-r[2], r[0]))]
    first, total = page_of(client, flight_id, sort="length", limit=30)
    assert [f["id"] for f in first] == expected[:30] and total == LARGE_FINDINGS
    last, total = page_of(client, flight_id, sort="length", limit=100, offset=LARGE_FINDINGS - 40)
    assert [f["id"] for f in last] == expected[-40:] and total == LARGE_FINDINGS
    beyond, total = page_of(client, flight_id, limit=10, offset=LARGE_FINDINGS)
    assert beyond == [] and total == LARGE_FINDINGS


def test_the_total_counts_the_filtered_list(large, client, rows):
    flight_id = large[1].flight_id
    sure = sorted((r for r in rows if r[1] >= 0.9), key=lambda r: (-r[1], r[0]))
    page, total = page_of(client, flight_id, min_confidence=0.9, limit=25, offset=5)
    assert total == len(sure)
    assert [f["id"] for f in page] == [r[0] for r in sure[5:30]]


def test_the_default_page_is_the_largest_and_holds_this_flight_whole(large, client, rows):
    page, total = page_of(client, large[1].flight_id)
    assert MAX_PAGE == LARGE_FINDINGS == total == len(page)
    assert {f["id"] for f in page} == {r[0] for r in rows}


@pytest.mark.parametrize(
    "params",
    [{"limit": 0}, {"limit": MAX_PAGE + 1}, {"offset": -1}, {"offset": 10**12}, {"limit": "ten"}],
    ids=["limit-0", "limit-too-big", "offset-negative", "offset-out-of-range", "limit-not-a-number"],
)
def test_a_bad_page_is_a_422_naming_the_parameter(large, client, params):
    (name,) = params
    for path in ("findings", "frames"):
        response = client.get(f"/api/flights/{large[1].flight_id}/{path}", params=params)
        assert response.status_code == 422, (path, response.text)
        assert [error["loc"] for error in response.json()["detail"]] == [["query", name]]
        assert TOTAL_HEADER not in response.headers


def test_a_page_of_frames_has_their_times_and_camera_positions(large, client):
    flight_id = large[1].flight_id
    response = client.get(f"/api/flights/{flight_id}/frames", params={"limit": 100, "offset": LARGE_FRAMES - 10})
    assert response.status_code == 200 and int(response.headers[TOTAL_HEADER]) == LARGE_FRAMES
    frames = response.json()
    assert [f["index"] for f in frames] == list(range(LARGE_FRAMES - 10, LARGE_FRAMES))
    for frame in frames:
        assert frame["timestamp"] == pytest.approx(frame_timestamp(frame["index"]), abs=1e-6)
        np.testing.assert_allclose(frame["position"], [camera_x(frame["index"]), 0.5, STANDOFF_M], atol=1e-9)


def detections_by_frame(*, frames: int, findings: int) -> Counter:
    """Frame index -> detections, from where tests/large_flight.py put each finding's sightings."""
    counts: Counter = Counter()
    for number in range(findings):
        centre = finding_frame(number, frames=frames, findings=findings)
        counts.update(min(max(centre + k - 1, 0), frames - 1) for k in range(DETECTIONS_PER_FINDING))
    return counts


def test_the_timeline_sums_up_ten_thousand_frames_in_as_many_bins_as_asked(large, client):
    flight_id = large[1].flight_id
    timeline = client.get(f"/api/flights/{flight_id}/frames/timeline", params={"bins": 600}).json()
    assert timeline["count"] == LARGE_FRAMES
    assert timeline["index_ranges"] == [[0, LARGE_FRAMES - 1]]
    assert timeline["first_timestamp"] == pytest.approx(frame_timestamp(0))
    assert timeline["last_timestamp"] == pytest.approx(frame_timestamp(LARGE_FRAMES - 1))
    bins = timeline["bins"]
    assert len(bins) == 600 and bins[0]["first"] == 0 and bins[-1]["last"] == LARGE_FRAMES - 1
    assert all(b["first"] == a["last"] + 1 for a, b in zip(bins, bins[1:], strict=False))
    assert {b["last"] - b["first"] + 1 for b in bins} <= {LARGE_FRAMES // 600, LARGE_FRAMES // 600 + 1}
    per_frame = detections_by_frame(frames=LARGE_FRAMES, findings=LARGE_FINDINGS)
    for b in bins:
        inside = [per_frame[i] for i in range(b["first"], b["last"] + 1)]
        assert (b["detections"], b["peak"]) == (sum(inside), max(inside))


def test_a_timeline_with_a_gap_names_its_runs_of_frames(migrated_settings):
    flight = make_large_flight(migrated_settings, frames=20, findings=2, name="gappy")
    engine = make_engine(migrated_settings.resolved_database_url)
    with transaction(session_factory(engine)) as session:  # frames 9 and 10 never arrived (no detections there)
        session.execute(delete(Frame).where(Frame.flight_id == flight.flight_id, Frame.index.in_([9, 10])))
    engine.dispose()
    with api_client(migrated_settings, role="viewer") as client:
        timeline = client.get(f"/api/flights/{flight.flight_id}/frames/timeline", params={"bins": 100}).json()
        assert client.get(f"/api/flights/{flight.flight_id}/frames/timeline", params={"bins": 0}).status_code == 422
        assert client.get("/api/flights/9999/frames/timeline").status_code == 404
    assert timeline["count"] == 18 and timeline["index_ranges"] == [[0, 8], [11, 19]]
    per_frame = detections_by_frame(frames=20, findings=2)
    indices = [*range(0, 9), *range(11, 20)]
    assert [(b["first"], b["last"]) for b in timeline["bins"]] == [(p, p) for p in range(18)]
    assert [b["detections"] for b in timeline["bins"]] == [per_frame[i] for i in indices]


def test_the_scene_holds_every_marker_and_pose_within_its_point_budget(large):
    settings, flight = large
    assert flight.structure_points > DEFAULT_MAX_POINTS  # so the budget has work to do
    engine = make_engine(settings.resolved_database_url)
    with session_factory(engine)() as session:
        row = session.get(Flight, flight.flight_id)
        content = load_scene_content(session, data_dir=settings.data_dir, flight=row)
        smaller = load_scene_content(session, data_dir=settings.data_dir, flight=row, max_points=20_000)
    engine.dispose()
    assert DEFAULT_MAX_POINTS / 4 < len(content.points) <= DEFAULT_MAX_POINTS
    assert len(content.colours) == len(content.points)
    assert len(smaller.points) <= 20_000
    # The thinned cloud still spans the panel the flight saw: x from 0 to the last frame's, y over its width.
    np.testing.assert_allclose(content.points.min(axis=0)[:2], [0.0, 0.0], atol=0.02)
    np.testing.assert_allclose(content.points.max(axis=0)[:2], [camera_x(LARGE_FRAMES - 1), 1.0], atol=0.02)
    assert len(content.markers) == LARGE_FINDINGS
    assert content.camera_to_world.shape == (LARGE_FRAMES, 4, 4)
    for index in (0, 4321, LARGE_FRAMES - 1):
        np.testing.assert_allclose(content.camera_to_world[index][:3, :3], CAMERA_TO_WORLD_ROTATION, atol=1e-12)
        np.testing.assert_allclose(content.camera_to_world[index][:3, 3], [camera_x(index), 0.5, STANDOFF_M])
