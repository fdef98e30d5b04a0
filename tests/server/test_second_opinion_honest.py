"""Honest second opinions: only hits of the target's class count towards "N of M detectors flag it", each hit
keeps its class, and each detector's verdict carries its measured reliability from the benchmark results."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from iiw.server.config import Settings
from iiw.server.db import upgrade
from iiw.server.models import SecondOpinionVerdict
from iiw.server.second_opinion.reliability import reliability_from_benchmarks, shipped_reliability
from iiw.server.second_opinion.tally import headline, tally, target_kind
from tests.support import api_client, ingest_into

RESULTS = Path(__file__).resolve().parents[2] / "benchmarks" / "results"


def verdict(detector: str, *hits: tuple[str, float]) -> SecondOpinionVerdict:
    evidence = {"target_kind": "crack", "hits": [{"kind": k, "confidence": c, "bbox": [0, 0, 1, 1]} for k, c in hits]}
    return SecondOpinionVerdict(detector=detector, evidence=evidence, frame_index=0, found=False, params={})


def test_only_hits_of_the_targets_class_count():
    verdicts = [
        verdict("baseline", ("crack", 0.9)),
        verdict("baseline"),
        verdict("yolo", ("dent", 0.31)),  # a dent beside the crack is no opinion on the crack
        verdict("yolo", ("dent", 0.4), ("crack", 0.2)),
        verdict("crackseg"),
    ]
    kind = target_kind(verdicts)
    counted = {t.detector: t for t in tally(verdicts, kind=kind)}
    assert kind == "crack"
    assert (counted["baseline"].frames_flagged, counted["baseline"].frames, counted["baseline"].best_confidence) == (
        1,
        2,
        0.9,
    )
    assert (counted["yolo"].frames_flagged, counted["yolo"].best_confidence, counted["yolo"].other_kinds) == (
        1,
        0.2,
        {"dent"},
    )
    assert not counted["crackseg"].flags
    only_dents = [verdict("yolo", ("dent", 0.31)), verdict("baseline", ("crack", 0.5))]
    assert headline(tally(only_dents, kind="crack"), kind="crack") == (
        "1 of 2 detectors flag a crack (yolo 0/1 frames, baseline 1/1 frames)"
    )


def test_the_shipped_reliability_is_what_the_benchmarks_measured():
    assert shipped_reliability() == reliability_from_benchmarks(RESULTS)
    neural = json.loads((RESULTS / "neural.json").read_text())
    crackseg = next(
        r for r in neural["crack_masks"] if r["detector"] == "crackseg (shipped)" and r["set"] == "cfd_crackforest"
    )
    # F1 is the harmonic mean of the precision and recall the benchmark recorded beside it.
    p, r = crackseg["precision"], crackseg["recall"]
    assert shipped_reliability()["crackseg"]["value"] == pytest.approx(2 * p * r / (p + r), abs=1e-3)
    yolo = shipped_reliability()["yolo"]
    assert yolo["metric"] == "crack AP50" and yolo["value"] == neural["defects"][0]["classes"]["crack"]["AP50"]
    assert all("benchmarks/results/neural.json" in figure["source"] for figure in shipped_reliability().values())


@pytest.fixture(scope="module")
def console(tmp_path_factory, sample_recording, module_database_url):
    upgrade(module_database_url)
    settings = Settings(
        data_dir=tmp_path_factory.mktemp("opinions") / "data", database_url=module_database_url, viser_port=8591
    )
    return settings, ingest_into(settings, sample_recording)


@pytest.mark.slow
def test_an_opinion_counts_only_crack_hits_and_shows_each_detectors_reliability(console):
    settings, flight_id = console
    with api_client(settings, role="inspector") as inspector:
        findings = inspector.get(f"/api/flights/{flight_id}/findings").json()
        finding = max(findings, key=lambda f: f["confidence"])
        response = inspector.post(f"/api/findings/{finding['id']}/second-opinions")
        assert response.status_code == 201, response.text
        opinion = response.json()
    assert opinion["target_kind"] == finding["kind"] == "crack"
    for v in opinion["verdicts"]:
        assert v["evidence"]["target_kind"] == "crack"
        assert v["found"] == any(h["kind"] == "crack" for h in v["evidence"]["hits"])
        assert all("kind" in h for h in v["evidence"]["hits"])
    by_name = {d["detector"]: d for d in opinion["detectors"]}
    for name, d in by_name.items():
        mine = [v for v in opinion["verdicts"] if v["detector"] == name]
        assert (d["frames"], d["frames_flagged"]) == (len(mine), sum(v["found"] for v in mine))
        others = {h["kind"] for v in mine for h in v["evidence"]["hits"]} - {"crack"}
        assert d["other_kinds"] == sorted(others)
    agreeing = sum(d["flags"] for d in opinion["detectors"])
    assert opinion["headline"].startswith(f"{agreeing} of {len(by_name)} detectors flag a crack")
    assert opinion["summary"].startswith(opinion["headline"])
    assert by_name["baseline"]["reliability"] == {**shipped_reliability()["baseline"]}
