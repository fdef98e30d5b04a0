"""The per-flight viser scene: what it holds, and that a client reaches it directly and through the app's proxy."""

from __future__ import annotations

import math
from dataclasses import replace

import msgspec
import numpy as np
import pytest
import viser
import zstandard
from websockets.sync.client import connect

from iiw.server.errors import Conflict, NotFound
from iiw.server.frames.storage import FlightStore
from iiw.server.models import Flight
from iiw.server.scene.drawing import FRUSTUM_COUNT, TRAJECTORY_SEGMENTS, _add_trajectory, build_scene
from iiw.server.scene.reads import load_scene_content
from iiw.server.scene.servers import SceneServers
from iiw.server.scene.viewers import TICKET_HEADER, Pick, SceneViewers
from tests.support import api_client, wait_for

VISER_PROTOCOL = f"viser-v{viser.__version__}"


@pytest.fixture(scope="module")
def scene(ingested, db, flight):
    settings, _ = ingested
    servers = SceneServers(host="127.0.0.1", first_port=settings.viser_port + 50)
    opened = servers.open(db, data_dir=settings.data_dir, flight=flight)
    yield servers, opened
    servers.stop_all()


def test_point_cloud_is_the_flights_structure(ingested, flight, scene):
    points, colours = FlightStore(ingested[0].data_dir, flight.artefact_dir).load_structure()
    _, opened = scene
    assert opened.point_cloud.points.shape == points.shape
    np.testing.assert_allclose(opened.point_cloud.points, points, atol=1e-6)
    np.testing.assert_array_equal(opened.point_cloud.colors, colours)


def test_one_marker_per_finding_at_its_position(flight, scene):
    _, opened = scene
    assert sorted(opened.facts) == sorted(f.id for f in flight.findings)
    for finding in flight.findings:
        np.testing.assert_allclose(opened.facts[finding.id].position, [finding.x, finding.y, finding.z], atol=1e-9)


def test_frustums_sit_on_the_camera_poses(flight, scene):
    _, opened = scene
    step = max(1, math.ceil(len(flight.frames) / FRUSTUM_COUNT))
    shown = flight.frames[::step]
    assert len(opened.frustums) == len(shown)
    camera_to_body = np.array(flight.camera.camera_to_body)
    for handle, frame in zip(opened.frustums, shown, strict=False):
        camera_to_world = np.array(frame.body_to_world) @ camera_to_body
        np.testing.assert_allclose(handle.position, camera_to_world[:3, 3], atol=1e-9)
        rotation = viser.transforms.SO3(np.asarray(handle.wxyz)).as_matrix()
        np.testing.assert_allclose(rotation, camera_to_world[:3, :3], atol=1e-6)
        assert handle.fov == pytest.approx(2 * math.atan(flight.camera.height / (2 * flight.camera.fy)))
    assert opened.trajectory is not None and len(opened.trajectory.points) == len(flight.frames) - 1


def test_a_long_flights_camera_path_is_drawn_through_evenly_spaced_poses(ingested):
    frames = 10_000
    # Pose i at x = i metres, so each drawn vertex names the pose it is.
    positions = np.column_stack([np.arange(frames, dtype=float), np.sin(np.arange(frames)), np.zeros(frames)])
    server = viser.ViserServer(host="127.0.0.1", port=ingested[0].viser_port + 60, verbose=False)
    try:
        segments = np.asarray(_add_trajectory(server, positions, scale=1.0).points)
    finally:
        server.stop()
    assert len(segments) <= TRAJECTORY_SEGMENTS
    np.testing.assert_array_equal(segments[1:, 0], segments[:-1, 1])  # one unbroken path
    drawn = np.concatenate([segments[:, 0, 0], segments[-1:, 1, 0]]).astype(int)
    np.testing.assert_allclose(segments[:, 0], positions[drawn[:-1]], atol=1e-4)
    assert drawn[0] == 0 and drawn[-1] == frames - 1
    gaps = np.diff(drawn)
    assert gaps.min() > 0 and gaps.max() <= math.ceil((frames - 1) / TRAJECTORY_SEGMENTS)


def test_selecting_a_marker_describes_the_finding(flight, scene):
    _, opened = scene
    finding = max(flight.findings, key=lambda f: f.confidence)
    opened.focus(finding.id, user_id=7)
    assert f"F{finding.id}" in opened.selected[7]
    assert f"{finding.confidence:.0%}" in opened.selected[7] and finding.kind in opened.selected[7]


def test_focusing_selects_a_finding_and_refuses_an_unknown_one(flight, scene):
    _, opened = scene
    finding = min(flight.findings, key=lambda f: f.confidence)
    opened.focus(finding.id, user_id=7)
    assert f"F{finding.id}" in opened.selected[7]
    with pytest.raises(NotFound, match="not in the 3D scene"):
        opened.focus(max(opened.facts) + 1, user_id=7)


def test_a_scene_starts_once_per_flight(ingested, db, flight, scene):
    servers, opened = scene
    assert servers.open(db, data_dir=ingested[0].data_dir, flight=flight) is opened
    assert servers.running(flight.id) is opened


def test_a_client_with_a_ticket_reaches_the_scene_server(scene):
    _, opened = scene
    ticket = opened.viewers.issue(7)
    with connect(
        f"ws://127.0.0.1:{opened.port}",
        subprotocols=[VISER_PROTOCOL],
        additional_headers={TICKET_HEADER: ticket},
        open_timeout=5,
    ) as socket:
        assert socket.subprotocol == VISER_PROTOCOL
        assert isinstance(socket.recv(timeout=5), bytes)


def test_the_app_serves_and_proxies_the_scene(ingested, flight):
    settings, flight_id = ingested
    with api_client(settings) as client:
        located = client.get(f"/api/flights/{flight_id}/scene").json()
        assert located["url"] == f"/scene/{flight_id}/"
        page = client.get(located["url"])
        assert page.status_code == 200 and "<html" in page.text[:2000].lower()
        with client.websocket_connect(f"/scene/{flight_id}", subprotocols=[VISER_PROTOCOL]) as socket:
            assert socket.accepted_subprotocol == VISER_PROTOCOL
            assert len(socket.receive_bytes()) > 0
        scene = client.app.state.scenes.running(flight_id)
        port = scene.port
    with pytest.raises(OSError):
        connect(f"ws://127.0.0.1:{port}", subprotocols=[VISER_PROTOCOL], open_timeout=2)


def sent_messages(payload: bytes) -> list[dict]:
    """The messages of one frame a viser server sends: the sizes of its zstd-compressed msgpack part (8 bytes each,
    little-endian), that part, then binary buffers (not read here)."""
    size, packed = (int.from_bytes(payload[at : at + 8], "little") for at in (0, 8))
    inner = zstandard.ZstdDecompressor().decompress(payload[16 : 16 + packed], max_output_size=size)
    return list(msgspec.msgpack.decode(inner)["messages"])


def first_messages(scene, *, user_id: int) -> dict[str, dict]:
    """By type, the messages a new viewer of `user_id`'s receives until the structure's points are among them."""
    with connect(
        f"ws://127.0.0.1:{scene.port}",
        subprotocols=[VISER_PROTOCOL],
        additional_headers={TICKET_HEADER: scene.viewers.issue(user_id)},
        max_size=None,
    ) as socket:
        received: dict[str, dict] = {}
        while "PointCloudMessage" not in received:
            received |= {m["type"]: m for m in sent_messages(socket.recv(timeout=5))}
    return received


def test_a_viewer_is_lit_without_shadows_and_without_an_environment_map_unless_a_model_needs_it(
    ingested, db, flight, scene
):
    _, opened = scene
    assert FlightStore(ingested[0].data_dir, flight.artefact_dir).load_structure_model() is None
    plain = first_messages(opened, user_id=8)
    assert plain["EnableLightsMessage"]["enabled"] and not plain["EnableLightsMessage"]["cast_shadow"]
    assert plain["EnvironmentMapMessage"]["hdri_data"] is None

    content = load_scene_content(db, data_dir=ingested[0].data_dir, flight=flight)
    model = (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32), np.array([[0, 1, 2]], np.int32))
    server = viser.ViserServer(host="127.0.0.1", port=ingested[0].viser_port + 61, verbose=False)
    viewers = SceneViewers()
    viewers.guard(server)
    try:
        modelled = build_scene(
            server, flight_id=flight.id, content=replace(content, structure_model=model), viewers=viewers
        )
        lit = first_messages(modelled, user_id=8)
    finally:
        server.stop()
    assert not lit["EnableLightsMessage"]["cast_shadow"]
    assert "EnvironmentMapMessage" not in lit  # viser's own map: the model's physically shaded surface reflects it


def test_a_flight_that_is_not_complete_has_no_scene(tmp_path):
    ingesting = Flight(name="half-done", status="ingesting", artefact_dir="flights/x")
    with pytest.raises(Conflict, match="ingesting"):
        load_scene_content(None, data_dir=tmp_path, flight=ingesting)


def test_a_review_restyles_its_marker_and_a_filter_lets_through_what_it_names(flight, scene):
    from iiw.server.scene.drawing import MarkerFilter

    _, opened = scene
    finding = max(flight.findings, key=lambda f: f.confidence)
    opened.restyle(finding.id, status="confirmed")
    assert opened.facts[finding.id].status == "confirmed" and "*confirmed*" in opened.facts[finding.id].describe()
    marker = opened.facts[finding.id]
    assert MarkerFilter().shows(marker)
    assert not MarkerFilter(statuses=frozenset({"new"})).shows(marker)
    assert MarkerFilter(statuses=frozenset({"confirmed"}), kinds=frozenset({marker.kind})).shows(marker)
    assert not MarkerFilter(min_confidence=marker.confidence + 1e-9).shows(marker)
    if marker.length_mm is not None:
        assert MarkerFilter(min_length_mm=marker.length_mm, max_length_mm=marker.length_mm).shows(marker)
        assert not MarkerFilter(max_length_mm=marker.length_mm - 0.1).shows(marker)
    opened.restyle(finding.id, status=finding.status)
    assert opened.facts[finding.id].status == finding.status


def test_a_marker_click_is_what_the_page_follows(flight, scene):
    _, opened = scene
    ticket = opened.viewers.issue(7)
    with connect(
        f"ws://127.0.0.1:{opened.port}", subprotocols=[VISER_PROTOCOL], additional_headers={TICKET_HEADER: ticket}
    ) as socket:
        socket.recv(timeout=5)
        (client_id,) = wait_for(lambda: opened.viewers.clients_of(7), timeout_s=10, what="the admitted viewer")
        count = opened.viewers.picked(7).count
        finding = flight.findings[0]
        opened.pick(finding.id, client_id=client_id)
        assert opened.viewers.picked(7) == Pick(count + 1, finding.id, None)
    with pytest.raises(NotFound, match="no frame"):
        opened.view_frame(len(flight.frames), user_id=7)
