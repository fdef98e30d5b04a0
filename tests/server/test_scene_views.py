"""Each user's own 3D view: two viser clients (two users) connected over the wire protocol the browser speaks, so
their filters, selections and cameras are checked apart; clicks on a marker and on a rivet arrive as the viewer's
own click messages and reach only the clicking user's page."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest
import viser
from sqlalchemy import select
from websockets.sync.client import connect

from iiw.pipelines.flight import PipelineChoice
from iiw.server.db import make_engine, session_factory, upgrade
from iiw.server.findings.service import weak_evidence
from iiw.server.models import Finding, Flight, Rivet
from iiw.server.reviews.service import UNREVIEWED
from iiw.server.scene.drawing import NO_SELECTION, STATUS_COLOURS, MarkerFilter
from iiw.server.scene.schemas import SceneFilterIn
from iiw.server.scene.servers import SceneServers
from iiw.server.scene.viewers import TICKET_HEADER
from tests.support import ingest_into, wait_for

VISER_PROTOCOL = f"viser-v{viser.__version__}"
ALICE, BOB = 41, 42  # user ids


@pytest.fixture(scope="module")
def scene(ingested, db, flight):
    settings, _ = ingested
    servers = SceneServers(host="127.0.0.1", first_port=settings.viser_port + 70)
    opened = servers.open(db, data_dir=settings.data_dir, flight=flight)
    yield opened
    servers.stop_all()


def _scene_of(database_url, folder, recording, choice: PipelineChoice, *, port_offset: int):
    """The scene of `recording` ingested as `choice` says into a database of its own, and a session on it."""
    from iiw.server.config import Settings

    upgrade(database_url)
    settings = Settings(data_dir=folder, database_url=database_url)
    flight_id = ingest_into(settings, recording, choice=choice)
    engine = make_engine(settings.resolved_database_url)
    servers = SceneServers(host="127.0.0.1", first_port=settings.viser_port + port_offset)
    with session_factory(engine)() as db:
        yield servers.open(db, data_dir=settings.data_dir, flight=db.get(Flight, flight_id)), db
    servers.stop_all()
    engine.dispose()


@pytest.fixture(scope="module")
def weak_scene(module_database_url, tmp_path_factory, tiny_recording):
    """A scene of a flight whose run reports nothing (reporting threshold 1), so that every finding is weak."""
    everything_weak = PipelineChoice(localization={"report_threshold": 1.0})
    folder = tmp_path_factory.mktemp("weak-scene")
    yield from _scene_of(module_database_url, folder, tiny_recording, everything_weak, port_offset=72)


@pytest.fixture(scope="module")
def rivet_scene(module_database_url, tmp_path_factory, tiny_recording):
    """A scene of a flight processed with the IIW detector, which locates rivets; and a session on its database."""
    folder = tmp_path_factory.mktemp("rivet-scene")
    yield from _scene_of(module_database_url, folder, tiny_recording, PipelineChoice(detector="iiw"), port_offset=71)


def camera_message(eye: tuple[float, float, float]) -> bytes:
    """What a browser's viewer sends once its camera exists (viser admits it as a client then)."""
    return msgspec.msgpack.encode(
        {
            "type": "ViewerCameraMessage",
            "wxyz": [1.0, 0.0, 0.0, 0.0],
            "position": list(eye),
            "fov": 1.0,
            "near": 0.01,
            "far": 100.0,
            "image_height": 480,
            "image_width": 640,
            "look_at": [0.0, 0.0, 0.0],
            "up_direction": [0.0, 0.0, 1.0],
        }
    )


def click_message(name: str, instance: int, *, owner: str) -> bytes:
    """What the viewer sends when a batched node's instance is clicked (`owner`: "" for the shared scene, the
    client's id for its own nodes)."""
    return msgspec.msgpack.encode(
        {
            "type": "SceneNodeClickMessage",
            "name": name,
            "instance_index": instance,
            "ray_origin": [0.0, 0.0, 1.0],
            "ray_direction": [0.0, 0.0, -1.0],
            "screen_pos": [0.5, 0.5],
            "modifier": None,
            "owner": owner,
        }
    )


def open_viewer(scene, user_id: int, eye: tuple[float, float, float]):
    """A new viewer of `user_id`'s, and its view in the scene (an earlier one, closed, may still be leaving)."""
    earlier = set(scene.views)
    socket = connect(
        f"ws://127.0.0.1:{scene.port}",
        subprotocols=[VISER_PROTOCOL],
        additional_headers={TICKET_HEADER: scene.viewers.issue(user_id)},
        open_timeout=5,
        max_size=None,
    )
    socket.send(camera_message(eye))
    (view,) = wait_for(
        lambda: [v for c, v in list(scene.views.items()) if c not in earlier and v.user_id == user_id],
        timeout_s=10,
        what=f"user {user_id}'s view",
    )
    return socket, view


def test_each_user_has_their_own_markers_selection_and_camera(scene, flight):
    alice_socket, alice = open_viewer(scene, ALICE, (1.0, 2.0, 3.0))
    bob_socket, bob = open_viewer(scene, BOB, (4.0, 5.0, 6.0))
    with alice_socket, bob_socket:
        everything = {f.id for f in flight.findings if not weak_evidence(f) or f.status != UNREVIEWED}
        assert set(alice.shown_ids) == set(bob.shown_ids) == everything
        for finding in flight.findings:
            shown = STATUS_COLOURS[finding.status] if finding.id in everything else None
            assert alice.colour_of(finding.id) == shown

        confident = max(flight.findings, key=lambda f: f.confidence)
        scene.set_filter(MarkerFilter(min_confidence=confident.confidence), user_id=ALICE)
        assert alice.shown_ids == [f.id for f in flight.findings if f.confidence >= confident.confidence]
        assert not weak_evidence(confident), "the most confident finding is reported"
        assert set(bob.shown_ids) == everything, "one user's filter never hides another's markers"
        np.testing.assert_allclose(
            np.asarray(alice.markers.batched_positions)[0], [confident.x, confident.y, confident.z], atol=1e-6
        )

        other = min(flight.findings, key=lambda f: f.confidence)
        scene.focus(other.id, user_id=BOB)
        assert f"F{other.id}" in bob.selection.content and f"{other.confidence:.0%}" in bob.selection.content
        assert alice.selection.content == NO_SELECTION, "one user's selection never shows in another's panel"
        np.testing.assert_allclose(bob.client.camera.look_at, [other.x, other.y, other.z], atol=1e-6)
        np.testing.assert_allclose(alice.client.camera.position, [1.0, 2.0, 3.0], atol=1e-9)

        scene.restyle(confident.id, status="confirmed")  # a review: everyone sees the new colour
        assert alice.colour_of(confident.id) == bob.colour_of(confident.id) == STATUS_COLOURS["confirmed"]
        scene.set_filter(MarkerFilter(statuses=frozenset({"new"})), user_id=BOB)
        assert confident.id not in bob.shown_ids and bob.colour_of(confident.id) is None
        scene.restyle(confident.id, status=confident.status)
        assert confident.id in bob.shown_ids or confident.status != "new"
        scene.set_filter(MarkerFilter(), user_id=ALICE)
        scene.set_filter(MarkerFilter(), user_id=BOB)


def test_weak_markers_show_once_asked_for_or_reviewed_as_the_queue_lists_them(weak_scene):
    scene, db = weak_scene
    findings = db.scalars(select(Finding).where(Finding.flight_id == scene.flight_id)).all()
    assert findings and all(weak_evidence(f) for f in findings), "a threshold of 1 reports nothing"
    alice_socket, alice = open_viewer(scene, ALICE, (1.0, 2.0, 3.0))
    with alice_socket:
        assert alice.shown_ids == [] and alice.markers is None
        scene.set_filter(SceneFilterIn(include_weak=True).marker_filter(), user_id=ALICE)
        assert set(alice.shown_ids) == {f.id for f in findings}
        scene.set_filter(MarkerFilter(), user_id=ALICE)
        reviewed = findings[0]
        scene.restyle(reviewed.id, status="confirmed")  # a weak finding an inspector reviewed stays in view
        assert alice.shown_ids == [reviewed.id] and alice.colour_of(reviewed.id) == STATUS_COLOURS["confirmed"]
        scene.restyle(reviewed.id, status="new")


def test_a_marker_click_reaches_only_the_clicking_users_page(scene, flight):
    alice_socket, alice = open_viewer(scene, ALICE, (1.0, 2.0, 3.0))
    with alice_socket:
        before_alice, before_bob = scene.viewers.picked(ALICE), scene.viewers.picked(BOB)
        instance = len(alice.shown_ids) - 1
        alice_socket.send(click_message("/findings", instance, owner=str(alice.client.client_id)))
        picked = wait_for(
            lambda: (p := scene.viewers.picked(ALICE)).count > before_alice.count and p, timeout_s=10, what="a pick"
        )
        assert picked.finding_id == alice.shown_ids[instance] and picked.rivet_id is None
        assert scene.viewers.picked(BOB) == before_bob


def test_a_rivet_is_clickable_and_names_its_rivet(rivet_scene):
    scene, db = rivet_scene
    located = db.scalars(select(Rivet.id).where(Rivet.flight_id == scene.flight_id, Rivet.x.is_not(None))).all()
    assert len(located) >= 10
    assert scene.rivets is not None and sorted(scene.rivet_ids) == sorted(located)
    assert len(np.asarray(scene.rivets.batched_positions)) == len(located)
    alice_socket, alice = open_viewer(scene, ALICE, (1.0, 2.0, 3.0))
    with alice_socket:
        before = scene.viewers.picked(ALICE).count
        alice_socket.send(click_message("/rivets", 2, owner=""))
        picked = wait_for(lambda: (p := scene.viewers.picked(ALICE)).count > before and p, timeout_s=10, what="pick")
        assert picked.rivet_id == scene.rivet_ids[2] and picked.finding_id is None
        rivet = db.get(Rivet, picked.rivet_id)
        np.testing.assert_allclose(
            np.asarray(scene.rivets.batched_positions)[2], [rivet.x, rivet.y, rivet.z], atol=1e-6
        )
        assert f"R{picked.rivet_id}" in alice.selection.content


def test_the_side_panel_starts_minimised(scene):
    from viser._messages import GuiSetPanelCollapsedMessage

    buffered = scene.server._websock_server._broadcast_buffer.message_from_id.values()
    collapsed = [m for m in buffered if isinstance(m, GuiSetPanelCollapsedMessage)]
    assert collapsed and collapsed[-1].collapsed is True
