"""Limits at the edge: request bodies, images checked from their headers before decoding, filter chain length,
live camera size, runs per flight and WebSocket message rates; each refusal a clear 4xx."""

from __future__ import annotations

import json
import struct
import zlib

import cv2
import numpy as np
import pytest
from starlette.websockets import WebSocketDisconnect

from iiw.pipelines.frames import CameraModel
from iiw.server.db import transaction
from iiw.server.edge import MessageRate
from iiw.server.errors import BadInput
from iiw.server.images import declared_size
from iiw.server.live.protocol import decode_message
from iiw.server.models import ProcessingRun
from tests.support import api_client


def _png_header_only(width: int, height: int) -> bytes:
    """A PNG that declares width x height and carries (almost) no pixels: what a hostile client sends."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    chunk = b"IHDR" + ihdr
    return b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + chunk + struct.pack(">I", zlib.crc32(chunk)) + b"\0" * 64


def test_an_oversized_body_is_refused_before_it_is_read(migrated_settings):
    with api_client(migrated_settings, role=None) as client:
        big = b'{"name": "x", "password": "' + b"a" * (2 << 20) + b'"}'
        declared = client.post("/api/auth/login", content=big, headers={"Content-Type": "application/json"})
        assert declared.status_code == 413 and "IIW_MAX_BODY_BYTES" in declared.json()["detail"]

        def chunks():
            for _ in range(64):
                yield b"a" * 65536

        streamed = client.post("/api/auth/login", content=chunks(), headers={"Content-Type": "application/json"})
        assert streamed.status_code == 413
        assert declared.headers["x-content-type-options"] == "nosniff"


def test_uploads_have_their_own_larger_limit(migrated_settings):
    with api_client(migrated_settings, role="lead") as client:
        body = b"not an archive" * 100_000  # 1.4 MB: over the default body limit, under the upload limit
        answer = client.post("/api/uploads", content=body, headers={"Content-Type": "application/octet-stream"})
        assert answer.status_code == 422  # read in full and refused as an archive, not as a body


@pytest.mark.parametrize("extension", [".png", ".jpg"])
def test_the_declared_size_is_read_from_the_header(extension):
    image = np.zeros((37, 53, 3), np.uint8)
    ok, data = cv2.imencode(extension, image)
    assert ok and declared_size(data.tobytes()) == (53, 37)
    assert declared_size(b"GIF89a...") is None


def test_a_live_frame_declaring_a_huge_image_is_refused_before_decoding():
    camera = CameraModel(fx=100.0, fy=100.0, cx=32.0, cy=24.0, width=64, height=48)
    part = _png_header_only(20000, 20000)
    header = json.dumps(
        {"timestamp": 0.0, "body_to_world": np.eye(4).tolist(), "colour": {"format": "png", "bytes": len(part)}}
    ).encode()
    with pytest.raises(BadInput, match="declares 20000x20000, the camera is 64x48"):
        decode_message(struct.pack(">I", len(header)) + header + part, camera=camera, index=0)


def test_a_long_filter_chain_is_refused(own_flight):
    settings, flight_id = own_flight
    with api_client(settings, role="inspector") as client:
        step = {"name": "clahe", "params": {}}
        too_long = client.put(f"/api/flights/{flight_id}/default-chain", json={"chain": [step] * 33})
        assert too_long.status_code == 422 and "IIW_MAX_CHAIN_STEPS" in too_long.json()["detail"]
        preview = client.post(f"/api/flights/{flight_id}/frames/0/preview", json={"chain": [step] * 33})
        assert preview.status_code == 422


def test_runs_of_one_flight_are_capped(own_flight):
    settings, flight_id = own_flight
    with api_client(settings, role="lead") as client:
        with transaction(client.app.state.session_factory) as session:
            session.add(ProcessingRun(flight_id=flight_id, number=99, status="running", pipeline={}))
        answer = client.post(f"/api/flights/{flight_id}/runs", json={"detector": "baseline"})
        assert answer.status_code == 429 and "IIW_MAX_RUNS_PER_FLIGHT" in answer.json()["detail"]


def test_a_live_camera_over_the_pixel_cap_is_refused(migrated_settings):
    settings = migrated_settings.model_copy(update={"max_image_pixels": 1_000_000})
    with api_client(settings, role="inspector") as client:
        with client.websocket_connect("/api/live") as socket:
            socket.send_text(
                json.dumps(
                    {
                        "type": "start",
                        "name": "huge",
                        "camera": {"fx": 1e4, "fy": 1e4, "cx": 2e3, "cy": 2e3, "width": 4000, "height": 4000},
                    }
                )
            )
            answer = json.loads(socket.receive_text())
        assert answer["type"] == "error" and "IIW_MAX_IMAGE_PIXELS" in answer["message"]


def test_message_rates_are_capped():
    rate = MessageRate(10.0, burst_s=1.0)
    assert sum(rate.allow() for _ in range(50)) == 10  # a burst of one second's worth, then refused


def test_a_scene_viewer_flooding_the_proxy_is_disconnected(ingested):
    import msgspec
    import viser
    from viser._messages import ViewerCameraMessage

    settings, flight_id = ingested
    flooded = settings.model_copy(update={"scene_max_messages_per_s": 5.0})
    with api_client(flooded, role="viewer") as client:
        with pytest.raises(WebSocketDisconnect) as closed:
            with client.websocket_connect(f"/scene/{flight_id}", subprotocols=[f"viser-v{viser.__version__}"]) as ws:
                # A well-formed camera update, as a browser sends while the view is dragged: the proxy must cut
                # the connection for its rate alone.
                camera = ViewerCameraMessage(
                    wxyz=(1.0, 0.0, 0.0, 0.0),
                    position=(0.0, 0.0, 1.0),
                    fov=1.0,
                    near=0.01,
                    far=100.0,
                    image_height=480,
                    image_width=640,
                    look_at=(0.0, 0.0, 0.0),
                    up_direction=(0.0, 0.0, 1.0),
                )
                update = msgspec.msgpack.encode(camera.as_serializable_dict())
                for _ in range(200):
                    ws.send_bytes(update)
                while True:
                    ws.receive_bytes()
        assert closed.value.code == 4429
