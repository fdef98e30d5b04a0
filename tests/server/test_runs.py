"""Processing runs: the migration that gives existing flights their run 1, and runs through the services."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import func, inspect, select, text

from iiw.pipelines.flight import PipelineChoice
from iiw.pipelines.recordings import open_recording
from iiw.server.config import Settings
from iiw.server.db import downgrade, make_engine, session_factory, upgrade
from iiw.server.errors import BadInput, NotFound
from iiw.server.findings.service import list_findings
from iiw.server.flights.ingest import ingest_recording
from iiw.server.models import Detection, Finding, Flight, ProcessingRun
from iiw.server.models import Frame as FrameRow
from iiw.server.runs.compare import compare_runs
from iiw.server.runs.process import execute_run, start_run
from iiw.server.runs.promotion import promote_run
from tests.conftest import DATABASES
from tests.support import api_client, wait_for

_ROWS = [
    "INSERT INTO structures (id, kind, identifier, created_at) VALUES (1, 'aircraft', 'N1', '2026-12-13 00:00:00')",
    "INSERT INTO flights (id, name, structure_id, source_path, source_format, status, frame_count, artefact_dir, "
    "pipeline, fusion_gate_m, created_at) VALUES (7, 'old', 1, '/r', 'native', 'complete', 1, 'flights/x', "
    '\'{"detector": {"name": "baseline"}}\', 0.15, \'2026-12-13 00:00:00\')',
    'INSERT INTO frames (id, flight_id, "index", timestamp, body_to_world, colour_path) '
    "VALUES (3, 7, 0, 0.0, '[]', 'f.jpg')",
    "INSERT INTO detections (id, frame_id, detector, params, kind, confidence, x0, y0, x1, y1, mask_png, truncated) "
    "VALUES (5, 3, 'baseline', '{}', 'crack', 0.9, 0, 0, 2, 2, :png, false)",
    "INSERT INTO findings (id, flight_id, kind, x, y, z, confidence, observation_count, status, version, "
    "created_at, updated_at) VALUES (9, 7, 'crack', 1, 2, 3, 0.9, 1, 'new', 1, '2026-12-13 00:00:00', "
    "'2026-12-13 00:00:00')",
]


@pytest.mark.parametrize("database_url", DATABASES, indirect=True)
def test_migration_makes_each_existing_flight_its_run_1_and_downgrades(database_url):
    engine = make_engine(database_url)
    upgrade(database_url, "0001")
    with engine.begin() as connection:
        for statement in _ROWS:
            connection.execute(text(statement), {"png": b"\x89PNG"} if ":png" in statement else {})
    upgrade(database_url, "0002")
    with engine.connect() as connection:
        run = connection.execute(text("SELECT id, flight_id, number, status, pipeline FROM processing_runs")).one()
        assert (run.flight_id, run.number, run.status) == (7, 1, "complete") and "baseline" in str(run.pipeline)
        assert connection.execute(text("SELECT run_id FROM detections WHERE id = 5")).scalar() == run.id
        assert connection.execute(text("SELECT run_id FROM findings WHERE id = 9")).scalar() == run.id
        assert connection.execute(text("SELECT default_chain FROM flights WHERE id = 7")).scalar() is None
    downgrade(database_url, "0001")
    inspector = inspect(engine)
    assert "processing_runs" not in inspector.get_table_names()
    assert "run_id" not in {c["name"] for c in inspector.get_columns("detections")}
    with engine.connect() as connection:
        assert connection.execute(text("SELECT count(*) FROM findings")).scalar() == 1
    engine.dispose()


# ---- runs through the services, the API and the CLI -----------------------------------------------

EMPHASIS = ({"name": "high_frequency_emphasis", "params": {"high_pass_gain": 3.0}},)


@pytest.fixture(scope="module")
def small_flight(tmp_path_factory) -> tuple[Settings, int]:
    """(settings, flight id): a 3-frame sample flight ingested into its own database, which these tests change."""
    from iiw.server.cli_commands import write_sample_flight

    root = tmp_path_factory.mktemp("runs")
    recording = write_sample_flight(root / "rec", trajectory="line", seed=0, frames=3, layout="native")
    url = f"sqlite:///{root / 'iiw.sqlite3'}"
    upgrade(url)
    settings = Settings(data_dir=root / "data", database_url=url, viser_port=8290)
    factory = session_factory(make_engine(url))
    return settings, ingest_recording(factory, recording=open_recording(recording), data_dir=settings.data_dir)


def _factory(settings: Settings):
    return session_factory(make_engine(settings.resolved_database_url))


def _reprocess(settings: Settings, flight_id: int, choice: PipelineChoice) -> int:
    factory = _factory(settings)
    started = start_run(factory, flight_ref=flight_id, choice=choice)
    execute_run(factory, started=started, data_dir=settings.data_dir)
    return started.number


def _positions(findings) -> np.ndarray:
    return np.array([[f.x, f.y, f.z] for f in findings]).reshape(-1, 3)


def test_a_run_keeps_its_provenance_and_becomes_the_flights_default_findings_once_promoted(small_flight):
    settings, flight_id = small_flight
    number = _reprocess(settings, flight_id, PipelineChoice(chain=EMPHASIS, params={"min_confidence": 0.4}))
    with _factory(settings)() as session:
        run = session.scalar(
            select(ProcessingRun).where(ProcessingRun.flight_id == flight_id, ProcessingRun.number == number)
        )
        assert number >= 2 and run.status == "complete" and run.frames_done == run.frame_count == 3
        (step,) = run.pipeline["filters"]
        assert step["name"] == "high_frequency_emphasis" and step["params"]["high_pass_gain"] == 3.0
        assert step["params"]["low_pass_fraction"] == 0.8 and step["schema"]["properties"]["high_pass_gain"]
        assert run.pipeline["detector"]["params"]["min_confidence"] == 0.4
        detections = session.scalars(select(Detection).where(Detection.run_id == run.id)).all()
        assert detections and all(d.params["min_confidence"] == 0.4 for d in detections)
        # A new run is a candidate: the reported run's findings stay listed by default until it is promoted.
        reported = session.get_one(Flight, flight_id).reported_run
        assert {f.run.number for f in list_findings(session, flight_id=flight_id, include_weak=True)} <= {reported}
        promote_run(session, flight=session.get_one(Flight, flight_id), number=number, actor="lead")
        session.commit()
        latest = [
            f for f in list_findings(session, flight_id=flight_id, include_weak=True) if f.not_found_again_in is None
        ]
        assert {f.run_id for f in latest} == {run.id}
        first = list_findings(session, flight_id=flight_id, run=1, include_weak=True)
        assert first and {f.run.number for f in first} == {1}
        assert session.scalar(select(func.count(Finding.id)).where(Finding.flight_id == flight_id)) >= len(first) + len(
            latest
        )


def test_a_stereo_chain_on_a_mono_flight_is_refused_before_a_run_starts(small_flight):
    settings, flight_id = small_flight
    with _factory(settings)() as session:
        runs_before = session.scalar(select(func.count(ProcessingRun.id)))
    with pytest.raises(BadInput, match="stereo_emphasis need\\(s\\) a stereo pair, and 3 frame\\(s\\)"):
        start_run(_factory(settings), flight_ref=flight_id, choice=PipelineChoice(chain=({"name": "stereo_emphasis"},)))
    with _factory(settings)() as session:
        assert session.scalar(select(func.count(ProcessingRun.id))) == runs_before


def test_a_failing_run_is_marked_failed_and_keeps_nothing(small_flight):
    settings, flight_id = small_flight
    with _factory(settings)() as session:
        before = list_findings(session, flight_id=flight_id, include_weak=True)
        frame = session.scalars(select(FrameRow).where(FrameRow.flight_id == flight_id).order_by(FrameRow.index)).all()[
            -1
        ]
        stored = settings.data_dir / frame.colour_path
    original = stored.read_bytes()
    stored.unlink()  # the last stored image goes missing: the run fails after processing the others
    try:
        with pytest.raises(NotFound, match="stored image is missing"):
            _reprocess(settings, flight_id, PipelineChoice())
    finally:
        stored.write_bytes(original)
    with _factory(settings)() as session:
        failed = session.scalars(
            select(ProcessingRun).where(ProcessingRun.flight_id == flight_id).order_by(ProcessingRun.number.desc())
        ).first()
        assert failed.status == "failed" and "stored image is missing" in failed.error
        assert failed.frames_done == 2 and not failed.detections and not failed.findings
        assert [f.id for f in list_findings(session, flight_id=flight_id, include_weak=True)] == [f.id for f in before]


def test_comparing_runs_matches_findings_by_position(small_flight):
    settings, flight_id = small_flight
    with _factory(settings)() as session:
        baseline = list_findings(session, flight_id=flight_id, run=1, include_weak=True)
        # Above the best detection of half the findings: their detections are all dropped (the margin covers the
        # small differences of detecting again on the stored, JPEG-compressed frames).
        best = sorted(max(d.confidence for d in f.detections) for f in baseline)
        floor = best[len(best) // 2] + 0.02
    strict = _reprocess(settings, flight_id, PipelineChoice(params={"min_confidence": floor}))
    with _factory(settings)() as session:
        flight = session.get(Flight, flight_id)
        baseline = list_findings(session, flight_id=flight_id, run=1, include_weak=True)
        stricter = list_findings(session, flight_id=flight_id, run=strict, include_weak=True)
        result = compare_runs(session, flight=flight, base=1, other=strict)
        assert 0 < len(stricter) < len(baseline)
        gate = flight.fusion_gate_m
        assert len(result.matched) + len(result.lost) == len(baseline)
        assert len(result.matched) + len(result.gained) == len(stricter)
        assert all(m.distance_m <= gate and m.base.kind == m.other.kind for m in result.matched)
        # Checked by brute force: a finding with no stricter finding within the gate is lost, and no lost and
        # gained findings were left apart that could have been paired.
        distances = np.linalg.norm(_positions(baseline)[:, None] - _positions(stricter)[None], axis=2)
        alone = {f.id for f, row in zip(baseline, distances, strict=False) if not (row <= gate).any()}
        assert alone and alone <= {f.id for f in result.lost}
        for lost in result.lost:
            assert all(np.linalg.norm(_positions([lost]) - _positions([g])) > gate for g in result.gained)
        # A run compared with itself keeps everything, at distance 0.
        same = compare_runs(session, flight=flight, base=1, other=1)
        assert not same.gained and not same.lost and all(m.distance_m == 0 for m in same.matched)


def test_the_api_starts_a_run_shows_its_progress_and_compares_it(small_flight):
    settings, flight_id = small_flight
    with api_client(settings) as client:
        saved = client.put(
            f"/api/flights/{flight_id}/default-chain",
            json={"chain": [{"name": "unsharp_mask", "params": {"amount": 2}}]},
        )
        assert saved.status_code == 200, saved.text
        assert saved.json()["chain"] == [
            {"name": "unsharp_mask", "params": {"amount": 2.0, "radius_px": 2.0, "threshold": 0.0}}
        ]
        started = client.post(f"/api/flights/{flight_id}/runs", json={"params": {"min_confidence": 0.5}})
        assert started.status_code == 202, started.text
        number = started.json()["number"]
        assert started.json()["frame_count"] == 3
        done = wait_for(
            lambda: (lambda r: r if r["status"] != "running" else None)(
                client.get(f"/api/flights/{flight_id}/runs/{number}").json()
            ),
            timeout_s=120,
            what="the run to finish",
        )
        assert done["status"] == "complete" and done["frames_done"] == 3, done
        # No chain in the request: the flight's saved default was used.
        assert [s["name"] for s in done["pipeline"]["filters"]] == ["unsharp_mask"]
        listed = client.get(f"/api/flights/{flight_id}/runs").json()
        assert [r["number"] for r in listed] == sorted(r["number"] for r in listed) and listed[0]["number"] == 1
        latest = client.get(f"/api/flights/{flight_id}/findings", params={"run": number}).json()
        every = client.get(f"/api/flights/{flight_id}/findings", params={"run": number, "all": "true"}).json()
        assert len(every) == done["finding_count"] and done["reported"] is False
        assert {f["id"] for f in latest} == {f["id"] for f in every if not f["weak_evidence"]}
        # A comparison takes every finding of both runs, weak ones included.
        first = client.get(f"/api/flights/{flight_id}/findings", params={"run": 1, "all": "true"}).json()
        comparison = client.get(f"/api/flights/{flight_id}/runs/compare", params={"base": 1, "other": number})
        assert comparison.status_code == 200, comparison.text
        body = comparison.json()
        assert len(body["matched"]) + len(body["lost"]) == len(first)
        assert len(body["matched"]) + len(body["gained"]) == len(every)
        assert client.get(f"/api/flights/{flight_id}/runs/99").status_code == 404
        bad = client.post(
            f"/api/flights/{flight_id}/runs", json={"chain": [{"name": "clahe", "params": {"clip_limit": 0}}]}
        )
        assert (
            bad.status_code == 422
            and "clip_limit" in bad.json()["detail"]
            and "range 1.0 to 40.0" in bad.json()["detail"]
        )


def _run_iiw(*args: str, settings: Settings) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("IIW_")}
    env["IIW_DATA_DIR"] = str(settings.data_dir)
    env["IIW_DATABASE_URL"] = settings.resolved_database_url
    return subprocess.run(
        [sys.executable, "-m", "iiw.server.cli", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        cwd=Path(__file__).resolve().parents[2],
    )


def test_cli_process_and_compare(small_flight):
    settings, flight_id = small_flight
    processed = _run_iiw(
        "process",
        str(flight_id),
        "--filter",
        "clahe",
        "--param",
        "clip_limit=3",
        "--filter",
        "high_frequency_emphasis",
        "--param",
        "high_pass_gain=2.5",
        "--detector",
        "baseline",
        "--param",
        "min_confidence=0.45",
        settings=settings,
    )
    assert processed.returncode == 0, processed.stderr
    number = int(processed.stdout.strip())
    with _factory(settings)() as session:
        run = session.scalar(
            select(ProcessingRun).where(ProcessingRun.flight_id == flight_id, ProcessingRun.number == number)
        )
        assert [
            (s["name"], s["params"].get("clip_limit", s["params"].get("high_pass_gain")))
            for s in run.pipeline["filters"]
        ] == [("clahe", 3.0), ("high_frequency_emphasis", 2.5)]
        assert run.pipeline["detector"]["params"]["min_confidence"] == 0.45
        expected = compare_runs(session, flight=run.flight, base=1, other=number)
    compared = _run_iiw("compare", str(flight_id), "1", str(number), "--format", "json", settings=settings)
    assert compared.returncode == 0, compared.stderr
    document = json.loads(compared.stdout)
    assert [f["id"] for f in document["gained"]] == [f.id for f in expected.gained]
    assert [f["id"] for f in document["lost"]] == [f.id for f in expected.lost]
    listed = _run_iiw("runs", str(flight_id), settings=settings)
    assert listed.returncode == 0 and f"{number}\tcomplete" in listed.stdout
    assert "clahe > high_frequency_emphasis | baseline" in listed.stdout


@pytest.mark.parametrize(
    "args, message",
    [
        (("--param", "x=1"), "--param x=1 must follow the --filter or --detector"),
        (("--filter", "clahe", "--param", "clip_limit=99"), "clip_limit: Input should be less than or equal to 40"),
        (("--filter", "sharpen"), "no filter named 'sharpen'"),
        (("--detector", "baseline", "--param", "nonsense"), "--param expects key=value"),
    ],
)
@pytest.mark.slow
def test_cli_process_errors_are_one_line(small_flight, args, message):
    settings, flight_id = small_flight
    result = _run_iiw("process", str(flight_id), *args, settings=settings)
    assert result.returncode == 2 and message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr


def test_matching_by_position_is_one_to_one_closest_first_and_within_class():
    from iiw.server.runs.compare import match_by_position

    def finding(x: float, kind: str = "crack") -> Finding:
        return Finding(kind=kind, x=x, y=0.0, z=0.0)

    before = [finding(0.0), finding(0.1), finding(1.0)]
    after = [finding(0.09), finding(1.0, kind="scratch"), finding(3.0), finding(0.2)]
    pairs = match_by_position(before, after, gate_m=0.15)
    # 0.09 pairs with 0.1 (0.01 m) rather than 0.0 (0.09 m); 0.0 then takes nothing (0.2 is 0.2 m away);
    # 0.2 pairs with nothing left within the gate; a scratch never matches a crack.
    assert [(before.index(p.base), after.index(p.other), round(p.distance_m, 6)) for p in pairs] == [(1, 0, 0.01)]
    assert match_by_position(before, [], gate_m=0.15) == []
    both = match_by_position([finding(0.0), finding(0.3)], [finding(0.05), finding(0.28)], gate_m=0.15)
    assert sorted(round(p.distance_m, 6) for p in both) == [0.02, 0.05]
