"""Localization through ingest: a stereo-only native recording gets its depth from the stereo pair and its findings land
on the true cracks; IIW's finding geometry reaches the API; a zig-zag flight has no duplicate findings."""

from __future__ import annotations

import numpy as np
import pytest
from sqlalchemy import select

from iiw.pipelines.fusion.lines import median_distance_to_line
from iiw.pipelines.geometry.evaluation import score_localization, visible_defects
from iiw.pipelines.recordings import open_recording
from iiw.pipelines.sample import generate_flight
from iiw.pipelines.sample.options import RenderOptions
from iiw.server.db import make_engine, session_factory
from iiw.server.findings.service import export_csv, export_json
from iiw.server.flights.ingest import ingest_recording
from iiw.server.frames.storage import FlightStore
from iiw.server.models import Finding, Flight
from tests.support import api_client


def _ingest(settings, recording):
    factory = session_factory(make_engine(settings.resolved_database_url))
    return factory, ingest_recording(factory, recording=recording, data_dir=settings.data_dir)


def _cracks_in_view(flight, recording):
    poses = [f.camera_to_world(recording.camera) for f in recording.frames()]
    cracks = [d for d in flight.ground_truth["defects"] if d["kind"] == "crack"]
    return cracks, visible_defects(cracks, camera=recording.camera, camera_to_world=poses)


@pytest.mark.slow
def test_a_stereo_only_recording_ingests_with_findings_on_the_cracks(migrated_settings, tmp_path):
    flight = generate_flight(
        trajectory="line", seed=7, frames=6, options=RenderOptions(stereo_baseline_m=0.095, depth=False)
    )
    folder = flight.write(tmp_path / "stereo")
    recording = open_recording(folder)
    assert recording.camera.right.baseline_m == pytest.approx(0.095)
    assert all(f.depth is None and f.right is not None for f in recording.frames())
    factory, flight_id = _ingest(migrated_settings, recording)
    with factory() as session:
        findings = session.scalars(select(Finding).where(Finding.flight_id == flight_id)).all()
    _, shown = _cracks_in_view(flight, recording)
    score = score_localization([[f.x, f.y, f.z] for f in findings], [d["position"] for d in shown], gate_m=0.05)
    assert score.matched == len(shown) >= 5  # every crack in view found within 50 mm
    assert score.errors_m.max() < 0.05 and score.unmatched_findings == 0
    # The structure cloud was built from the stereo depth: it lies on the panel, x = 1 m.
    with factory() as session:
        store = FlightStore(migrated_settings.data_dir, session.get(Flight, flight_id).artefact_dir)
        points, _ = store.load_structure()
    assert len(points) > 1000 and np.median(np.abs(points[:, 0] - 1.0)) < 0.005
    with api_client(migrated_settings) as client:
        items = client.get(f"/api/flights/{flight_id}/findings").json()
    finding = next(f for f in items if f["kind"] == "crack")
    assert len(finding["covariance"]) == 3 and len(finding["position_sigma_mm"]) == 3
    assert all(0 < s < 50 for s in finding["position_sigma_mm"])
    assert len(finding["polyline"]) >= 2 and finding["width_mean_mm"] > 0
    # The exports carry the same uncertainty and widths: sigma = sqrt of the covariance's diagonal, in mm.
    with factory() as session:
        row = session.get(Finding, finding["id"])
        sigma_mm = [float(np.sqrt(row.covariance[k][k])) * 1000 for k in range(3)]
        exported = export_json(session, flight=session.get(Flight, flight_id))["findings"]
        table = export_csv(session, flight=session.get(Flight, flight_id)).splitlines()
    record = next(r for r in exported if r["id"] == finding["id"])
    assert record["position_sigma_mm"] == pytest.approx(sigma_mm)
    assert record["width_max_mm"] == pytest.approx(row.width_max_mm, abs=0.005)
    columns = dict(
        zip(
            table[0].split(","),
            next(t for t in table[1:] if t.startswith(f"{finding['id']},")).split(","),
            strict=False,
        )
    )
    assert [float(columns[f"sigma_{axis}_mm"]) for axis in "xyz"] == pytest.approx(sigma_mm, abs=0.005)
    assert float(columns["width_mean_mm"]) == pytest.approx(row.width_mean_mm, abs=0.005)


@pytest.mark.slow
def test_zigzag_flight_has_no_duplicate_findings(migrated_settings, tmp_path):
    flight = generate_flight(trajectory="zigzag", seed=101, frames=16)
    folder = flight.write(tmp_path / "zigzag")
    recording = open_recording(folder)
    factory, flight_id = _ingest(migrated_settings, recording)
    with factory() as session:
        findings = session.scalars(select(Finding).where(Finding.flight_id == flight_id)).all()
        cracks, shown = _cracks_in_view(flight, recording)
        lines = [np.asarray(c["polyline"]) for c in cracks]
        owners = [
            int(np.argmin([median_distance_to_line(np.array([[f.x, f.y, f.z]]), line) for line in lines]))
            for f in findings
        ]
        # Every finding lies on a true crack, and no crack has two findings.
        assert all(
            min(median_distance_to_line(np.array([[f.x, f.y, f.z]]), line) for line in lines) < 0.01 for f in findings
        )
        assert len(owners) == len(set(owners))
        seen_more_than_once = [f for f in findings if f.observation_count > 1]
        assert len(seen_more_than_once) >= len(shown) - 1
    score = score_localization([[f.x, f.y, f.z] for f in findings], [d["position"] for d in shown])
    assert score.matched == len(shown) and score.mean_error_m < 0.01


def test_scene_draws_crack_lines_and_a_loaded_structure_model(migrated_settings, tmp_path):
    import trimesh

    from iiw.pipelines.recordings.structure_model import load_structure_model
    from iiw.server.scene.servers import SceneServers

    flight = generate_flight(trajectory="line", seed=7, frames=4)
    folder = flight.write(tmp_path / "line")
    trimesh.creation.box(extents=(0.01, 3.0, 1.3)).export(tmp_path / "panel.stl")
    placed = np.eye(4)
    placed[:3, 3] = [1.005, 0.0, 1.0]  # the panel's skin, 10 mm thick, behind the painted face at x = 1 m
    model = load_structure_model(tmp_path / "panel.stl", model_to_world=placed)
    factory = session_factory(make_engine(migrated_settings.resolved_database_url))
    flight_id = ingest_recording(
        factory, recording=open_recording(folder), data_dir=migrated_settings.data_dir, structure_model=model
    )
    servers = SceneServers(host="127.0.0.1", first_port=migrated_settings.viser_port + 70)
    try:
        with factory() as session:
            row = session.get(Flight, flight_id)
            opened = servers.open(session, data_dir=migrated_settings.data_dir, flight=row)
            nodes = opened.server.scene._handle_from_node_name  # viser keeps no public list of scene nodes
            mesh = nodes["/structure_model"]
            np.testing.assert_allclose(mesh.vertices, model.vertices)
            # Each viewer draws every crack from the scene's facts (one line node per viewer, in world metres), so
            # the facts must hold each finding's stored world line.
            assert set(opened.facts) == {finding.id for finding in row.findings}
            for finding in row.findings:
                np.testing.assert_allclose(opened.facts[finding.id].polyline, finding.polyline, atol=1e-5)
    finally:
        servers.stop_all()


@pytest.mark.slow
def test_cli_writes_a_stereo_only_flight_and_names_a_bad_structure_model(tmp_path):
    from tests.server.test_cli import run_iiw

    url = f"sqlite:///{tmp_path / 'cli.sqlite3'}"
    written = run_iiw(
        "sample-flight",
        str(tmp_path / "stereo"),
        "--frames",
        "2",
        "--stereo-baseline",
        "0.095",
        "--no-depth",
        env_dir=tmp_path / "data",
        database_url=url,
    )
    assert written.returncode == 0, written.stderr
    recording = open_recording(tmp_path / "stereo")
    assert recording.camera.right is not None and all(f.depth is None for f in recording.frames())
    bad = run_iiw(
        "sample-flight", str(tmp_path / "far"), "--standoff", "9", env_dir=tmp_path / "data", database_url=url
    )
    assert bad.returncode != 0 and "standoff_m must be between 0.3 and 3 metres" in bad.stderr
    assert "Traceback" not in bad.stderr and not (tmp_path / "far").exists()
    (tmp_path / "model.obj").write_text("this is not a mesh\n")
    refused = run_iiw(
        "ingest",
        str(tmp_path / "stereo"),
        "--structure-model",
        str(tmp_path / "model.obj"),
        env_dir=tmp_path / "data",
        database_url=url,
    )
    assert refused.returncode != 0 and "model.obj" in refused.stderr and "Traceback" not in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1
