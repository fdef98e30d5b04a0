"""The domain check: a recording whose depth does not lie on one smooth surface (an office, not a structure's
skin) is flagged out of domain at ingest, and the flight and its report say so; the sample flight is in domain."""

from __future__ import annotations

import io

import numpy as np
import pytest
from pypdf import PdfReader

from iiw.pipelines.domain import SurfaceFit, domain_check, surface_fit
from iiw.server.config import Settings
from iiw.server.db import upgrade
from tests.conftest import SHARED_DATA
from tests.support import api_client, ingest_into

FR1_DESK = SHARED_DATA / "tum_rgbd_fr1_desk_subset"
INTRINSICS = {"fx": 500.0, "fy": 500.0, "cx": 320.0, "cy": 240.0}


def camera_x(depth: np.ndarray) -> np.ndarray:
    """Camera-frame x (m) of every pixel at `depth`."""
    u = np.arange(depth.shape[1])[None, :]
    return (u - INTRINSICS["cx"]) * depth / INTRINSICS["fx"]


def test_a_tilted_plane_and_a_curved_skin_are_one_surface_a_step_is_not():
    plane = np.fromfunction(lambda v, u: 1.0 + 0.0004 * u + 0.0002 * v, (480, 640))
    assert surface_fit(plane, **INTRINSICS).inlier_fraction == 1.0
    # A fuselage of 1.5 m radius seen from 0.8 m: z = 2.3 - sqrt(1.5^2 - x^2) to well within 1 % over the view.
    skin = np.full((480, 640), 0.8)
    for _ in range(5):  # fixed point: the depth depends on x, which depends on the depth
        skin = 2.3 - np.sqrt(1.5**2 - camera_x(skin) ** 2)
    assert surface_fit(skin, **INTRINSICS).on_surface
    # Two surfaces half a metre apart, each filling half of the view: at most half the points lie on either.
    step = np.where(np.arange(640)[None, :] < 320, 1.0, 1.5) * np.ones((480, 1))
    fit = surface_fit(step, **INTRINSICS)
    assert fit.inlier_fraction <= 0.5 + 1e-9 and not fit.on_surface
    missing = np.zeros((480, 640))
    assert surface_fit(missing, **INTRINSICS) == SurfaceFit(points=0, inlier_fraction=0.0)


def test_a_recording_is_in_domain_when_half_its_frames_show_one_surface():
    on, off, empty = SurfaceFit(5000, 0.97), SurfaceFit(5000, 0.1), SurfaceFit(10, 1.0)
    assert domain_check([on, on, off, empty]).in_domain is True
    assert domain_check([on, off, off]).in_domain is False
    assert (domain_check([on, off]).in_domain, domain_check([on, off]).frames_checked) == (True, 2)
    assert domain_check([empty]).in_domain is None


@pytest.fixture(scope="module")
def settings(tmp_path_factory, module_database_url):
    upgrade(module_database_url)
    return Settings(data_dir=tmp_path_factory.mktemp("domain") / "data", database_url=module_database_url)


@pytest.mark.slow
def test_the_sample_flight_is_in_domain(settings, sample_recording):
    flight_id = ingest_into(settings, sample_recording)
    with api_client(settings, role="viewer") as viewer:
        check = viewer.get(f"/api/flights/{flight_id}").json()["domain_check"]
        report = viewer.get(f"/api/flights/{flight_id}/report.json").json()
    assert check["in_domain"] is True and check["frames_on_surface"] == check["frames_checked"] > 0
    assert report["flight"]["domain_check"] == check


@pytest.mark.skipif(not FR1_DESK.is_dir(), reason=f"shared data set {FR1_DESK.name} is not here")
@pytest.mark.slow
def test_an_office_recording_is_out_of_domain_and_its_report_says_so(settings):
    flight_id = ingest_into(settings, FR1_DESK)
    with api_client(settings, role="viewer") as viewer:
        flight = viewer.get(f"/api/flights/{flight_id}").json()
        listed = next(f for f in viewer.get("/api/flights").json() if f["id"] == flight_id)
        pdf = viewer.get(f"/api/flights/{flight_id}/report.pdf")
    check = flight["domain_check"]
    assert check["in_domain"] is False and check["frames_checked"] == 9 and check["frames_on_surface"] == 0
    assert listed["domain_check"] == check
    # The TUM clock is Unix time: fr1 desk was recorded on 2011-05-10.
    assert (flight["recorded_at"][:10], flight["recorded_from"]) == ("2011-05-10", "recording")
    text = " ".join(page.extract_text() for page in PdfReader(io.BytesIO(pdf.content)).pages)
    assert "does not look like a structure surface the detectors were built for" in " ".join(text.split())
