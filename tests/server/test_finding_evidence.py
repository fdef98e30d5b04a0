"""Each stored finding's evidence and calibrated confidence, and the reporting threshold, through the API, the
exports, the report and `iiw findings`, on a really ingested sample flight in a database of this module's own."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest

from iiw.pipelines.geometry.params import DEFAULT_LOCALIZATION
from iiw.server.cli import main as iiw
from iiw.server.config import Settings, get_settings
from iiw.server.db import make_engine, session_factory, transaction, upgrade
from iiw.server.models import Finding
from tests.support import api_client, ingest_into

# A crack's projected line lies within its detection's box but for the crack's own width and the localization
# error (a few millimetres at 1 m, at 600 px focal length: a few pixels).
BOX_TOLERANCE_PX = 12


@pytest.fixture(scope="module")
def evidenced(tmp_path_factory, sample_recording, module_database_url):
    """(settings, flight_id) of the sample flight ingested into this module's own database (per backend)."""
    root = tmp_path_factory.mktemp("evidence")
    upgrade(module_database_url)
    settings = Settings(data_dir=root / "data", database_url=module_database_url, viser_port=8391)
    return settings, ingest_into(settings, sample_recording)


@pytest.fixture(scope="module")
def inspector(evidenced):
    with api_client(evidenced[0], role="inspector") as client:
        yield client


def _every(client, flight_id, **params):
    return client.get(f"/api/flights/{flight_id}/findings", params={"all": "true", **params}).json()


def test_every_finding_has_the_frames_of_its_detections_and_the_frames_that_missed_it(evidenced, inspector):
    _, flight_id = evidenced
    findings = _every(inspector, flight_id)
    assert findings
    for finding in findings:
        detail = inspector.get(f"/api/findings/{finding['id']}").json()
        evidence = finding["evidence"]
        assert evidence["detected"] == detail["frame_indices"]
        assert evidence["frames_detected"] == len(detail["frame_indices"])
        assert evidence["frames_in_view"] == len(evidence["detected"]) + len(evidence["missed"])
        others = set(evidence["missed"]) | set(evidence["occluded"]) | set(evidence["unresolved"])
        assert not others & set(evidence["detected"])
        assert len(others) == len(evidence["missed"]) + len(evidence["occluded"]) + len(evidence["unresolved"])
        assert finding["detector_confidence"] == pytest.approx(max(o["confidence"] for o in detail["observation_list"]))
        assert 0.0 < finding["confidence"] < 1.0


def test_the_projected_line_lies_on_each_detection_and_inside_the_missed_frames(evidenced, inspector):
    _, flight_id = evidenced
    finding = max(_every(inspector, flight_id), key=lambda f: f["evidence"]["frames_detected"])
    detail = inspector.get(f"/api/findings/{finding['id']}").json()
    boxes = {o["frame_index"]: o["bbox"] for o in detail["observation_list"]}
    strip = inspector.get(f"/api/findings/{finding['id']}/evidence").json()
    assert strip["frames_in_view"] == finding["evidence"]["frames_in_view"]
    assert [f["index"] for f in strip["frames"]] == sorted(
        finding["evidence"]["detected"] + finding["evidence"]["missed"]
    )
    for frame in strip["frames"]:
        line = np.asarray(frame["polyline_px"])
        assert frame["detected"] == (frame["index"] in boxes)
        if frame["detected"]:
            x0, y0, x1, y1 = boxes[frame["index"]]
            inside = (
                (line[:, 0] >= x0 - BOX_TOLERANCE_PX)
                & (line[:, 0] <= x1 + BOX_TOLERANCE_PX)
                & (line[:, 1] >= y0 - BOX_TOLERANCE_PX)
                & (line[:, 1] <= y1 + BOX_TOLERANCE_PX)
            )
            assert inside.mean() >= 0.9, (frame["index"], boxes[frame["index"]], line.tolist())
        else:  # could have seen it: at least half the line inside the 848 x 480 image
            inside = (line[:, 0] >= 0) & (line[:, 0] <= 847) & (line[:, 1] >= 0) & (line[:, 1] <= 479)
            assert inside.mean() >= 0.5
    assert inspector.get("/api/findings/999999/evidence").status_code == 404


def _set_confidences(settings: Settings, values: dict[int, float]) -> None:
    factory = session_factory(make_engine(settings.resolved_database_url))
    with transaction(factory) as session:
        for finding_id, confidence in values.items():
            session.get(Finding, finding_id).confidence = confidence


def _cli(settings: Settings, *args: str, capsys) -> str:
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("IIW_DATABASE_URL", settings.database_url)
        patch.setenv("IIW_DATA_DIR", str(settings.data_dir))
        get_settings.cache_clear()
        try:
            capsys.readouterr()
            assert iiw(["findings", *args]) == 0
            return capsys.readouterr().out
        finally:
            get_settings.cache_clear()


def test_weak_findings_are_listed_on_request_and_a_reviewed_one_keeps_its_review(evidenced, inspector, capsys):
    settings, flight_id = evidenced
    ids = [f["id"] for f in _every(inspector, flight_id, sort="id")]
    assert len(ids) >= 3
    # One finding just below the default threshold, one at it, the rest well above.
    threshold = DEFAULT_LOCALIZATION.report_threshold
    weak, at, strong = ids[0], ids[1], ids[2:]
    _set_confidences(settings, {weak: threshold - 0.01, at: threshold, **dict.fromkeys(strong, 0.9)})

    shown = inspector.get(f"/api/flights/{flight_id}/findings", params={"sort": "id"}).json()
    assert [f["id"] for f in shown] == ids[1:]
    assert not any(f["weak_evidence"] for f in shown)
    every = _every(inspector, flight_id, sort="id")
    assert [(f["id"], f["weak_evidence"]) for f in every] == [(weak, True)] + [(i, False) for i in ids[1:]]

    exported = inspector.get(f"/api/flights/{flight_id}/findings.json").json()["findings"]
    assert [f["id"] for f in exported] == sorted(ids[1:], key=lambda i: (-0.9 if i != at else -threshold, i))
    rows = list(csv.DictReader(io.StringIO(inspector.get(f"/api/flights/{flight_id}/findings.csv?all=true").text)))
    assert {int(r["id"]): r["weak_evidence"] for r in rows} == {i: str(i == weak) for i in ids}
    assert all(int(r["frames_detected"]) >= 1 for r in rows)

    from_cli = json.loads(_cli(settings, str(flight_id), capsys=capsys))["findings"]
    assert sorted(f["id"] for f in from_cli) == ids[1:]
    with_weak = json.loads(_cli(settings, str(flight_id), "--all", capsys=capsys))["findings"]
    assert sorted(f["id"] for f in with_weak) == ids
    assert next(f for f in with_weak if f["id"] == weak)["weak_evidence"] is True

    version = next(f for f in every if f["id"] == weak)["version"]
    response = inspector.patch(f"/api/findings/{weak}/review", json={"version": version, "disposition": "false_alarm"})
    assert response.status_code == 200, response.text
    shown = inspector.get(f"/api/flights/{flight_id}/findings", params={"sort": "id"}).json()
    assert [f["id"] for f in shown] == ids
    assert shown[0]["weak_evidence"] is True and shown[0]["disposition"] == "false_alarm"
    report = inspector.get(f"/api/flights/{flight_id}/report.json").json()["findings"]
    assert [(r["id"], r["weak_evidence"]) for r in report] == [(weak, True)] + [(i, False) for i in ids[1:]]
    assert all(r["frames_detected"] >= 1 and r["frames_in_view"] >= r["frames_detected"] for r in report)
