"""The report built for aircraft maintenance, on the hand-built flight of tests/report_flight.py (a camera whose
image right is world -x, four findings at known world positions, a frame of stations, stringers and buttlines).

Checked: structure coordinates and their uncertainty against hand computation, the diagram not mirrored, the PDF
page by page with pypdf (DRAFT on every page until the sign-off, a page with images per finding that needs action,
the header, the recording's own date, the completeness check), JSON and CSV with the same content, clean crops with
a scale bar of the right length, the header and frame API with its roles."""

from __future__ import annotations

import base64
import csv
import io
import json
import re
from datetime import UTC, datetime

import cv2
import numpy as np
import pytest
from pydantic import ValidationError
from pypdf import PdfReader

from iiw.server.cli import main as iiw
from iiw.server.config import get_settings
from iiw.server.db import make_engine, session_factory, transaction
from iiw.server.errors import BadInput
from iiw.server.frames.storage import load_colour
from iiw.server.models import Finding, Flight, ProcessingRun
from iiw.server.reports.diagram import CameraView, location_diagram
from iiw.server.reports.images import CLOUD_SCALE, STRIP_PX, points_png, report_crop
from iiw.server.reports.pages import finding_page
from iiw.server.reports.service import report_html
from iiw.server.reviews.crops import detection_crop
from iiw.server.structures.frame import StructureFrame, parse_frame_file
from tests.report_flight import (
    CAMERA_AT,
    CAMERA_ROTATION,
    COVARIANCE,
    FINDINGS,
    FX,
    HEADER,
    RECORDED,
    STRUCTURE_FRAME,
    WIDTH,
    build_flight,
    project,
)
from tests.support import account_name, api_client


@pytest.fixture
def built(migrated_settings):
    return migrated_settings, build_flight(migrated_settings)


def _review(client, finding_id: int, review: dict) -> None:
    version = client.get(f"/api/findings/{finding_id}").json()["version"]
    answer = client.patch(f"/api/findings/{finding_id}/review", json={"version": version, **review})
    assert answer.status_code == 200, answer.text


def _pages(pdf: bytes) -> list[tuple[str, int]]:
    """(text, number of images it draws) per page. WeasyPrint lists every image in every page's resources, so the
    images a page shows are the image XObjects its content stream paints (`/name Do`)."""
    pages = []
    for page in PdfReader(io.BytesIO(pdf)).pages:
        resources = page["/Resources"].get("/XObject", {})
        painted = re.findall(r"/([^\s/]+) Do", page.get_contents().get_data().decode("latin-1"))
        images = sum(1 for name in painted if resources[f"/{name}"].get_object()["/Subtype"] == "/Image")
        pages.append((page.extract_text(), images))
    return pages


def test_structure_coordinates_and_their_uncertainty_are_the_hand_computed_ones():
    frame = StructureFrame.model_validate(STRUCTURE_FRAME)
    world = np.array([FINDINGS["left"][0], FINDINGS["right"][0]])
    values = frame.values(frame.offsets_m(world))
    # STA 500 + 254 mm / 25.4 mm; S-10 + (-100 mm) / 200 mm (numbered downwards); BL 0 on the skin.
    assert values[0] == pytest.approx([510.0, 9.5, 0.0])
    assert values[1] == pytest.approx([500 - 200 / 25.4, 9.5, 0.0])
    # 1 mm along x in inches, 3 mm along z in stringer pitches, 2 mm along y in inches.
    assert frame.sigmas(COVARIANCE) == pytest.approx([1 / 25.4, 3 / 200, 2 / 25.4])


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            {
                "axes": [
                    STRUCTURE_FRAME["axes"][0],
                    {**STRUCTURE_FRAME["axes"][1], "direction": [1, 0, -1]},
                    STRUCTURE_FRAME["axes"][2],
                ]
            },
            "not square",
        ),
        (
            {
                "axes": [
                    STRUCTURE_FRAME["axes"][0],
                    {**STRUCTURE_FRAME["axes"][1], "pitch_mm": None},
                    STRUCTURE_FRAME["axes"][2],
                ]
            },
            "pitch_mm",
        ),
        ({"axes": [STRUCTURE_FRAME["axes"][0]] * 3}, "three different names"),
        ({"origin": [0, 0, float("nan")]}, "finite"),
        (
            {
                "axes": [
                    STRUCTURE_FRAME["axes"][0],
                    {**STRUCTURE_FRAME["axes"][1], "direction": [0, 0, 0]},
                    STRUCTURE_FRAME["axes"][2],
                ]
            },
            "zero vector",
        ),
    ],
)
def test_a_bad_structure_frame_is_refused_with_what_is_wrong(change, message):
    with pytest.raises(ValidationError, match=message):
        StructureFrame.model_validate({**STRUCTURE_FRAME, **change})


def test_a_structure_frame_file_is_bounded_and_read_as_json():
    assert parse_frame_file(json.dumps(STRUCTURE_FRAME).encode(), name="frame.json").axes[1].pitch_mm == 200
    with pytest.raises(BadInput, match="at most"):
        parse_frame_file(b" " * 20_000, name="big.json")
    with pytest.raises(BadInput, match="frame.json: axes"):
        parse_frame_file(json.dumps({**STRUCTURE_FRAME, "axes": []}).encode(), name="frame.json")


def test_the_diagram_keeps_left_and_right_as_in_the_photos():
    """The finding left in the image is left in the diagram, though its station (and world x) is the larger."""
    left, right = FINDINGS["left"][0], FINDINGS["right"][0]
    assert project(left)[0] < project(right)[0] < WIDTH, "placed left and right in the frame"
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = CAMERA_ROTATION, CAMERA_AT
    frame = StructureFrame.model_validate(STRUCTURE_FRAME)
    layout = location_diagram(
        frame,
        CameraView.of(pose[None]),
        findings=[{"id": 1, "status": "new", "world": left}, {"id": 2, "status": "new", "world": right}],
        cloud=np.zeros((0, 3)),
    )
    markers = {m["id"]: m for m in layout["markers"]}
    assert markers[1]["x"] < markers[2]["x"]
    assert markers[1]["y"] == pytest.approx(markers[2]["y"])  # same height on the skin, same height on the page
    assert (layout["across"]["label"], layout["across"]["grows"]) == ("STA", -1)  # stations grow to the left here
    assert (layout["upright"]["label"], layout["upright"]["grows"]) == ("S", -1)  # stringers are numbered downwards
    assert layout["end_on"] == {"label": "BL", "toward_camera": True}
    # One scale both ways: the page distance between the markers is their 454 mm apart times the bar's scale.
    per_metre = layout["scale_bar"]["length"] / layout["scale_bar"]["metres"]
    assert markers[2]["x"] - markers[1]["x"] == pytest.approx(0.454 * per_metre)
    # The ticks say the station: STA 510 is drawn where the left finding is.
    ticks = dict((text, x) for x, text in layout["across"]["ticks"])
    assert ticks["510"] == pytest.approx(markers[1]["x"])


def test_a_report_crop_is_clean_and_its_scale_bar_is_true(built):
    settings, ids = built
    engine = make_engine(settings.resolved_database_url)
    try:
        with session_factory(engine)() as session:
            detection = session.get_one(Finding, ids["left"]).detections[0]
            image = load_colour(settings.data_dir, detection.frame.colour_path)
            clean = detection_crop(settings.data_dir, detection, margin=48, outline=False)
            x0, y0 = max(0, detection.x0 - 48), max(0, detection.y0 - 48)
            assert np.array_equal(clean, image[y0 : y0 + clean.shape[0], x0 : x0 + clean.shape[1]])
            crop = report_crop(settings.data_dir, detection, view="raw", fx=FX)
    finally:
        engine.dispose()
    enlarged = 3  # the 126 px wide crop is enlarged to print at >= 320 px
    assert crop.shape[1] == clean.shape[1] * enlarged and crop.shape[0] == clean.shape[0] * enlarged + STRIP_PX
    # At 1 m with fx = 300 px a pixel is 3.33 mm: the bar is 200 mm, 60 frame pixels, 180 printed.
    dark = crop[-STRIP_PX + 11, :, 0] < 60
    start = int(np.argmax(dark))
    bar = int(np.argmin(dark[start:]))  # the bar's run of dark pixels, before its label
    assert bar == pytest.approx(180, abs=2)


def test_the_report_page_by_page_before_and_after_sign_off(built):
    settings, ids = built
    flight_id = ids["flight"]
    with api_client(settings, role="inspector") as inspector, api_client(settings, role="lead") as lead:
        for name, (_, review) in FINDINGS.items():
            _review(inspector, ids[name], review)
        # Only a lead defines the frame; anyone may read it; an inspector enters the header.
        assert inspector.put(f"/api/flights/{flight_id}/structure-frame", json=STRUCTURE_FRAME).status_code == 403
        assert lead.put(f"/api/flights/{flight_id}/structure-frame", json=STRUCTURE_FRAME).status_code == 200
        bad = {**STRUCTURE_FRAME, "axes": STRUCTURE_FRAME["axes"][:2]}
        assert lead.put(f"/api/flights/{flight_id}/structure-frame", json=bad).status_code == 422
        assert inspector.get(f"/api/flights/{flight_id}/structure-frame").json()["frame"]["axes"][2]["direction"] == [
            0.0,
            1.0,
            0.0,
        ]
        partial = {k: v for k, v in HEADER.items() if k not in ("task_card", "lighting")}
        assert inspector.put(f"/api/flights/{flight_id}/report-metadata", json=partial).status_code == 200
        assert inspector.put(f"/api/flights/{flight_id}/report-metadata", json={"method": "x-ray"}).status_code == 422

        completeness = inspector.get(f"/api/flights/{flight_id}/report/completeness").json()
        assert completeness["complete"] is False and completeness["draft"] is True
        assert completeness["unreviewed"] == [ids["unreviewed"]]
        assert any("Task card" in line and "Lighting" in line for line in completeness["missing"])
        assert "not signed off" in completeness["missing"]
        assert f"1 finding needing action without a severity: F{ids['right']}" in completeness["missing"]

        draft_pdf = inspector.get(f"/api/flights/{flight_id}/report.pdf").content
        as_json = inspector.get(f"/api/flights/{flight_id}/report.json").json()
        as_csv = list(csv.DictReader(io.StringIO(inspector.get(f"/api/flights/{flight_id}/report.csv").text)))

        _review(inspector, ids["unreviewed"], {"disposition": "dent"})
        _review(inspector, ids["right"], {"severity": "minor"})
        assert inspector.put(f"/api/flights/{flight_id}/report-metadata", json=HEADER).status_code == 200
        assert lead.post(f"/api/flights/{flight_id}/signoffs", json={"statement": "accepted"}).status_code == 201
        assert inspector.get(f"/api/flights/{flight_id}/report/completeness").json() == {
            "complete": True,
            "missing": [],
            "unreviewed": [],
            "draft": False,
        }
        signed_pdf = inspector.get(f"/api/flights/{flight_id}/report.pdf").content
        # A header edited after the sign-off voids it: a draft again.
        assert (
            inspector.put(f"/api/flights/{flight_id}/report-metadata", json={**HEADER, "zone": "192"}).status_code
            == 200
        )
        assert inspector.get(f"/api/flights/{flight_id}/report.json").json()["draft"] is True

    draft = _pages(draft_pdf)
    assert all("DRAFT" in text for text, _ in draft)
    first = draft[0][0]
    for value in (
        "A320-214",
        "MSN 4711",
        "D-AIZA",
        "191 lower shell",
        "AMM 05-51-11",
        "Detailed visual inspection",
        "A. Kowalski",
        "B1 licence 12345",
        "NRC 2026-0042",
        "2011-05-10 12:44:13 UTC",
        "NOT SIGNED OFF",
    ):
        assert value in first, value
    assert "Incomplete" in first and "F" + str(ids["unreviewed"]) in first and "Task card" in first
    # A page per finding needing action: confirmed, NDI follow-up, and major though unreviewed; not the scratch.
    action = {name: next((p for p in draft if f"Finding F{ids[name]}:" in p[0]), None) for name in FINDINGS}
    assert action["cosmetic"] is None
    for name in ("left", "right", "unreviewed"):
        text, images = action[name]
        assert images == 3, f"{name}: the context view and a crop from each of its two frames"
        assert "t = 0.00 s" in text and "t = 0.50 s" in text  # frame times from the flight's start
        assert "80.4 ±1.6 mm" in text and "0.62 mm" in text
    left_text = action["left"][0]
    assert "STA 510.00 ±0.04 in, S 9.500 ±0.015, BL 0.00 ±0.08 in" in left_text
    assert "Confirmed crack" in left_text and "critical" in left_text and "at a rivet" in left_text
    assert account_name("inspector") in left_text
    assert "Needs NDI follow-up" in action["right"][0]
    table = next(text for text, _ in draft if "Location diagram" in text)
    assert all(f"F{ids[name]}" in table for name in FINDINGS)  # "No." is the finding's id

    assert draft[0][1] == 0 and action["cosmetic"] is None  # the first page and the scratch show no photo
    signed = _pages(signed_pdf)
    assert not any("DRAFT" in text for text, _ in signed)
    assert f"Signed off by {account_name('lead')}" in signed[0][0] and "Complete" in signed[0][0]

    # JSON and CSV: the same rows, each CSV row led by the header's columns.
    rows = {r["id"]: r for r in as_json["findings"]}
    left = rows[ids["left"]]
    assert (left["structure_station_in"], left["structure_stringer"], left["structure_buttline_in"]) == (
        510.0,
        9.5,
        0.0,
    )
    assert left["structure_station_sigma_in"] == pytest.approx(1 / 25.4, abs=1e-3)
    assert left["structure_stringer_sigma"] == pytest.approx(0.015, abs=1e-4)
    assert (left["length_mm"], left["length_sigma_mm"], left["width_max_mm"]) == (80.4, 1.6, 0.62)
    assert (left["first_seen_s"], left["last_seen_s"], left["needs_action"]) == (0.0, 0.5, True)
    assert rows[ids["cosmetic"]]["needs_action"] is False and rows[ids["unreviewed"]]["needs_action"] is True
    assert as_json["flight"]["recorded"] == datetime.fromtimestamp(RECORDED, UTC).isoformat()
    assert as_json["flight"]["recorded_from"] == "recording"
    assert list(as_csv[0]) == [*as_json["header"], *as_json["findings"][0]]
    for line in as_csv:
        row = rows[int(line["id"])]
        assert {k: line[k] for k in as_json["header"]} == {
            k: "" if v is None else str(v) for k, v in as_json["header"].items()
        }
        assert {k: line[k] for k in row} == {k: "" if v is None else str(v) for k, v in row.items()}


def test_the_drawn_diagram_puts_the_markers_where_the_layout_says(built):
    settings, ids = built
    with api_client(settings, role="lead") as lead:
        assert lead.put(f"/api/flights/{ids['flight']}/structure-frame", json=STRUCTURE_FRAME).status_code == 200
    engine = make_engine(settings.resolved_database_url)
    try:
        with session_factory(engine)() as session:
            html = report_html(session, flight=session.get_one(Flight, ids["flight"]), data_dir=settings.data_dir)
    finally:
        engine.dispose()
    drawn = {
        int(found[0]): (float(found[1]), float(found[2]))
        for found in re.findall(r'class="marker" data-finding="(\d+)" cx="([-\d.]+)" cy="([-\d.]+)"', html)
    }
    assert set(drawn) == {ids[name] for name in FINDINGS}
    # Left in the photo, left on the page; the lower crack (world z -0.15, stringer 10.75) drawn lower.
    assert drawn[ids["left"]][0] < drawn[ids["unreviewed"]][0] < drawn[ids["right"]][0]
    assert project(FINDINGS["left"][0])[0] < project(FINDINGS["unreviewed"][0])[0] < project(FINDINGS["right"][0])[0]
    assert drawn[ids["cosmetic"]][1] > drawn[ids["left"]][1]


def test_the_structure_frame_is_set_from_a_file_on_the_command_line(built, tmp_path, capsys):
    settings, ids = built
    good, bad = tmp_path / "frame.json", tmp_path / "bad.json"
    good.write_text(json.dumps(STRUCTURE_FRAME))
    bad.write_text(json.dumps({**STRUCTURE_FRAME, "origin": [0, 0]}))
    flight = str(ids["flight"])
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("IIW_DATABASE_URL", settings.database_url)
        patch.setenv("IIW_DATA_DIR", str(settings.data_dir))
        get_settings.cache_clear()
        try:
            assert iiw(["structure-frame", flight, "--set", str(good)]) == 0
            assert json.loads(capsys.readouterr().out)["axes"][1]["pitch_mm"] == 200
            assert iiw(["structure-frame", flight, "--set", str(bad)]) == 2
            assert "bad.json: origin" in capsys.readouterr().err
            assert iiw(["structure-frame", flight]) == 0  # the bad file changed nothing
            assert json.loads(capsys.readouterr().out)["description"] == STRUCTURE_FRAME["description"]
            assert iiw(["structure-frame", flight, "--clear"]) == 0
            assert json.loads(capsys.readouterr().out) is None
        finally:
            get_settings.cache_clear()


def test_a_finding_page_shows_enhanced_crops_only_when_its_run_enhanced_the_frames(built):
    settings, ids = built
    engine = make_engine(settings.resolved_database_url)

    def crops() -> list[dict]:
        with session_factory(engine)() as session:
            return finding_page(session, {"id": ids["left"]}, data_dir=settings.data_dir, start=RECORDED)["crops"]

    def decoded(uri: str) -> np.ndarray:
        return cv2.imdecode(np.frombuffer(base64.b64decode(uri.split(",", 1)[1]), np.uint8), cv2.IMREAD_COLOR)

    try:
        plain = crops()
        assert [c["frame"] for c in plain] == [1, 2] and all(c["enhanced"] is None for c in plain)
        assert [c["t_s"] for c in plain] == pytest.approx([0.0, 0.5])
        with transaction(session_factory(engine)) as session:
            run = session.get_one(Finding, ids["left"]).run
            session.get_one(ProcessingRun, run.id).pipeline = {"filters": [{"name": "clahe", "params": {}}]}
        enhanced = crops()
    finally:
        engine.dispose()
    assert all(c["enhanced"] is not None for c in enhanced)
    raw, filtered = decoded(enhanced[0]["raw"]), decoded(enhanced[0]["enhanced"])
    assert raw.shape == filtered.shape and np.abs(raw.astype(int) - filtered.astype(int)).mean() > 2


def test_the_structures_cloud_is_drawn_as_one_picture_with_a_dot_per_point():
    picture = cv2.imdecode(
        np.frombuffer(points_png(np.array([[10.0, 20.0], [100.0, 5.5], [-3.0, 1.0]]), width=200, height=50), np.uint8),
        cv2.IMREAD_UNCHANGED,
    )
    assert picture.shape == (50 * CLOUD_SCALE, 200 * CLOUD_SCALE, 4)
    drawn = np.argwhere(picture[:, :, 3] > 0)
    # Two points inside (2x2 raster pixels each), the one left of the diagram dropped.
    assert len(drawn) == 8
    assert {tuple(p) for p in drawn} >= {
        (20 * CLOUD_SCALE, 10 * CLOUD_SCALE),
        (round(5.5 * CLOUD_SCALE), 100 * CLOUD_SCALE),
    }
