"""The preview endpoint: a stored frame (or stereo pair) through a chain, its errors, and a saved default chain."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest

from iiw.pipelines.enhance.monoscopic import HighFrequencyEmphasisParams, high_frequency_emphasis
from iiw.pipelines.enhance.stereoscopic import AugmentedStereoParams, StereoViewParams, stereo_view
from iiw.pipelines.frames import CameraModel, Frame
from iiw.server.db import make_engine, session_factory
from iiw.server.flights.ingest import ingest_recording
from iiw.server.frames.storage import load_colour
from iiw.server.models import Frame as FrameRow
from tests.conftest import shared_data
from tests.support import api_client


def decode(data: bytes) -> np.ndarray:
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert image is not None, "not a decodable image"
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB) if image.ndim == 3 else image


@pytest.fixture(scope="module")
def client(ingested):
    with api_client(ingested[0]) as test_client:
        yield test_client


def test_the_preview_is_the_stored_frame_through_the_chain(client, ingested, db, flight):
    settings, flight_id = ingested
    stored = load_colour(
        settings.data_dir, db.query(FrameRow).filter_by(flight_id=flight_id, index=2).one().colour_path
    )
    chain = [{"name": "high_frequency_emphasis", "params": {"high_pass_gain": 4.0}}]
    response = client.post(f"/api/flights/{flight_id}/frames/2/preview", json={"chain": chain, "format": "png"})
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == "image/png" and "filter;dur=" in response.headers["server-timing"]
    expected = high_frequency_emphasis(
        stored, params=HighFrequencyEmphasisParams(high_pass_gain=4.0, low_pass_fraction=0.8, kernel_sigma_px=3.0)
    )
    assert np.array_equal(decode(response.content), expected)
    # JPEG is the default; with no chain the preview is the frame as stored.
    plain = client.post(f"/api/flights/{flight_id}/frames/2/preview", json={})
    assert plain.headers["content-type"] == "image/jpeg"
    assert np.abs(decode(plain.content).astype(int) - stored).mean() < 2.0


def test_a_preview_with_a_detector_draws_its_detections(client, ingested, flight):
    _, flight_id = ingested
    body = {"chain": [], "format": "png", "detector": {"name": "baseline", "params": {}}}
    marked = client.post(f"/api/flights/{flight_id}/frames/5/preview", json=body)
    plain = client.post(f"/api/flights/{flight_id}/frames/5/preview", json={"format": "png"})
    assert marked.status_code == 200, marked.text
    count = int(marked.headers["x-detection-count"])
    changed = np.any(decode(marked.content) != decode(plain.content), axis=2)
    assert (count > 0) == changed.any()


@pytest.mark.parametrize(
    "body, status, message",
    [
        (
            {"chain": [{"name": "high_frequency_emphasis", "params": {"high_pass_gain": 12}}]},
            422,
            "high_pass_gain: Input should be less than or equal to 10 (range 0.0 to 10.0)",
        ),
        (
            {"chain": [{"name": "clahe", "params": {"tile_grid": 0}}]},
            422,
            "tile_grid: Input should be greater than or equal",
        ),
        ({"chain": [{"name": "unsharp_mask", "params": {"amout": 1}}]}, 422, "amout: Extra inputs are not permitted"),
        ({"chain": [{"name": "glow"}]}, 422, "no filter named 'glow'"),
        ({"chain": [{"name": "stereo_emphasis"}]}, 422, "needs a stereo pair"),
        ({"detector": {"name": "baseline", "params": {"min_confidence": 2}}}, 422, "min_confidence"),
    ],
)
def test_bad_previews_name_what_is_wrong(client, ingested, body, status, message):
    _, flight_id = ingested
    response = client.post(f"/api/flights/{flight_id}/frames/0/preview", json=body)
    assert response.status_code == status and message in response.json()["detail"], response.text


def test_a_preview_of_a_missing_frame_is_404(client, ingested):
    response = client.post(f"/api/flights/{ingested[1]}/frames/999/preview", json={})
    assert response.status_code == 404 and "no frame 999" in response.json()["detail"]


@dataclass(frozen=True)
class PairRecording:
    """A stereo recording built in memory: what ingest reads from a recording, with right images."""

    name: str
    pairs: list[tuple[np.ndarray, np.ndarray]]
    path: Path = Path("/in-memory")
    format: str = "stereo-test"
    structure: dict = None

    @property
    def camera(self) -> CameraModel:
        height, width = self.pairs[0][0].shape[:2]
        return CameraModel(fx=500.0, fy=500.0, cx=width / 2, cy=height / 2, width=width, height=height)

    @property
    def frame_count(self) -> int:
        return len(self.pairs)

    def frames(self):
        for index, (left, right) in enumerate(self.pairs):
            yield Frame(
                index=index, timestamp=index * 0.1, colour=left, depth=None, body_to_world=np.eye(4), right=right
            )


def _stereo_flight(settings, pairs) -> int:
    recording = PairRecording(name="pair", pairs=pairs, structure={"kind": "scene", "identifier": "stereo"})
    factory = session_factory(make_engine(settings.resolved_database_url))
    return ingest_recording(factory, recording=recording, data_dir=settings.data_dir)


def test_a_stereo_flight_previews_through_stereo_filters(migrated_settings):
    rng = np.random.default_rng(5)
    left = cv2.GaussianBlur(rng.integers(0, 255, (48, 64, 3)).astype(np.uint8), (5, 5), 0)
    right = np.roll(left, -4, axis=1)
    flight_id = _stereo_flight(migrated_settings, [(left, right)])
    with api_client(migrated_settings) as app:
        chain = [
            {"name": "disparity_adjust", "params": {"horizontal_px": 4}},
            {"name": "stereo_view", "params": {"mode": "side_by_side"}},
        ]
        response = app.post(f"/api/flights/{flight_id}/frames/0/preview", json={"chain": chain, "format": "png"})
        assert response.status_code == 200, response.text
        view = decode(response.content)
        stored_left = load_colour(migrated_settings.data_dir, f"flights/{_folder(migrated_settings)}/frames/000000.jpg")
        assert view.shape == (48, 128, 3) and np.array_equal(view[:, :64], stored_left)
        overlay = app.post(
            f"/api/flights/{flight_id}/frames/0/preview", json={"chain": chain, "detector": {"name": "baseline"}}
        )
        assert overlay.status_code == 422 and "stereo view" in overlay.json()["detail"]


def _folder(settings) -> str:
    (folder,) = [p.name for p in (settings.data_dir / "flights").iterdir()]
    return folder


@pytest.mark.shared_data
def test_middlebury_cones_as_an_anaglyph(migrated_settings):
    folder = shared_data("middlebury2003_cones")
    left, right = (cv2.cvtColor(cv2.imread(str(folder / n)), cv2.COLOR_BGR2RGB) for n in ("im2.png", "im6.png"))
    flight_id = _stereo_flight(migrated_settings, [(left, right)])
    with api_client(migrated_settings) as app:
        chain = [
            {"name": "augmented_stereo_emphasis", "params": {"depth_offset_px": 5}},
            {"name": "stereo_view", "params": {"mode": "anaglyph"}},
        ]
        response = app.post(f"/api/flights/{flight_id}/frames/0/preview", json={"chain": chain, "format": "png"})
        assert response.status_code == 200, response.text
    root = migrated_settings.data_dir / "flights" / _folder(migrated_settings) / "frames"
    stored = [
        load_colour(root.parent.parent, f"{root.parent.name}/frames/{n}") for n in ("000000.jpg", "000000_right.jpg")
    ]
    from iiw.pipelines.enhance.stereoscopic import augmented_stereo_emphasis

    pair = augmented_stereo_emphasis(
        stored[0],
        right=stored[1],
        params=AugmentedStereoParams(
            high_pass_gain=2.0, low_pass_fraction=0.8, kernel_sigma_px=3.0, threshold_sigmas=2.5, depth_offset_px=5
        ),
    )
    assert np.array_equal(
        decode(response.content), stereo_view(pair.left, right=pair.right, params=StereoViewParams(mode="anaglyph"))
    )


def test_the_default_chain_is_validated_and_saved(migrated_settings):
    rng = np.random.default_rng(6)
    image = rng.integers(0, 255, (32, 32, 3)).astype(np.uint8)
    flight_id = _stereo_flight(migrated_settings, [(image, image)])
    with api_client(migrated_settings) as app:
        assert app.get(f"/api/flights/{flight_id}/default-chain").json() == {"chain": []}
        bad = app.put(
            f"/api/flights/{flight_id}/default-chain", json={"chain": [{"name": "clahe", "params": {"clip_limit": 50}}]}
        )
        assert bad.status_code == 422 and "clip_limit" in bad.json()["detail"]
        assert app.get(f"/api/flights/{flight_id}/default-chain").json() == {"chain": []}
        good = app.put(f"/api/flights/{flight_id}/default-chain", json={"chain": [{"name": "clahe"}]})
        assert good.status_code == 200
        assert app.get(f"/api/flights/{flight_id}/default-chain").json() == {
            "chain": [{"name": "clahe", "params": {"clip_limit": 2.0, "tile_grid": 8}}]
        }


def test_kept_image_buffers_spare_a_preview_its_page_faults():
    """With malloc's thresholds raised (as the app does at start), a 1280x720 emphasis reuses the memory freed by the
    previous one instead of faulting in some 3,500 fresh pages each time."""
    import resource

    from iiw.server.enhance.buffers import keep_freed_image_buffers

    if not keep_freed_image_buffers():
        pytest.skip("not glibc")
    image = np.random.default_rng(7).integers(0, 255, (720, 1280, 3)).astype(np.uint8)
    high_frequency_emphasis(
        image, params=HighFrequencyEmphasisParams(high_pass_gain=2.0, low_pass_fraction=0.8, kernel_sigma_px=3.0)
    )
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(5):
        high_frequency_emphasis(
            image, params=HighFrequencyEmphasisParams(high_pass_gain=2.0, low_pass_fraction=0.8, kernel_sigma_px=3.0)
        )
    faults_per_call = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 5
    assert faults_per_call < 300, faults_per_call  # 14 MB of fresh pages would be about 3,500
