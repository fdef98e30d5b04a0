"""`iiw stream RECORDING --url URL`: replay any recording at its real rate as a vehicle's live session."""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from urllib.parse import urlsplit, urlunsplit

from iiw.pipelines.frames import CameraModel
from iiw.pipelines.geometry.params import DEFAULT_LOCALIZATION
from iiw.server.cli_support import frame_policy_from
from iiw.server.errors import BadInput
from iiw.server.live.protocol import encode_frame


@dataclass
class StreamReport:
    """What a replay saw: the flight, frames sent/processed/skipped by the frame policy/dropped/rejected, the
    latency from sending each processed frame (by sequence number) to receiving its processed message with the
    findings it updated, the server's own latency (arrival to commit), and the last findings."""

    flight_id: int | None = None
    sent: int = 0
    processed: int = 0
    processed_while_playing: int = 0
    skipped: int = 0
    dropped: int = 0
    rejected: int = 0
    latencies_s: dict[int, float] = field(default_factory=dict)
    server_s: dict[int, float] = field(default_factory=dict)  # by sequence: from its arrival to its commit
    skipped_sequences: list[int] = field(default_factory=list)
    dropped_sequences: list[int] = field(default_factory=list)
    findings: list[dict] = field(default_factory=list)
    complete: dict | None = None
    error: str | None = None


def _websocket_url(url: str) -> str:
    parts = urlsplit(url)
    if parts.scheme not in ("http", "https", "ws", "wss") or not parts.netloc:
        raise BadInput(f"--url must be the console's address such as http://127.0.0.1:8000, not {url!r}")
    scheme = {"http": "ws", "https": "wss"}.get(parts.scheme, parts.scheme)
    return urlunsplit((scheme, parts.netloc, parts.path.rstrip("/") + "/api/live", "", ""))


def _sign_in(url: str, user: str, password: str) -> str:
    """The session cookie for `user`; BadInput with the server's reason if the login is refused."""
    import httpx

    try:
        response = httpx.post(
            url.rstrip("/") + "/api/auth/login", json={"name": user, "password": password}, timeout=10
        )
    except httpx.HTTPError as error:
        raise BadInput(f"cannot reach the console at {url}: {error}") from None
    if response.status_code != 200:
        raise BadInput(f"login as {user!r} refused: {response.json().get('detail', response.status_code)}")
    cookie = response.cookies.get("iiw_session")
    if cookie is None:
        raise BadInput(f"the console at {url} accepted the login but set no session cookie")
    return cookie


def start_message(
    *,
    name: str,
    structure: dict[str, str],
    camera: CameraModel,
    detector: str = "baseline",
    params: dict | None = None,
    chain: list | None = None,
    gate_mm: float = DEFAULT_LOCALIZATION.gate_m * 1000.0,
    frame_policy: dict | None = None,
) -> dict:
    """The session's start message (docs/live-protocol.md) for a vehicle with `camera`."""
    return {
        "type": "start",
        "name": name,
        "structure": structure,
        "camera": {
            "fx": camera.fx,
            "fy": camera.fy,
            "cx": camera.cx,
            "cy": camera.cy,
            "width": camera.width,
            "height": camera.height,
            "camera_to_body": camera.camera_to_body.tolist(),
            "distortion": list(camera.distortion),
            "right": None
            if camera.right is None
            else {
                "fx": camera.right.fx,
                "fy": camera.right.fy,
                "cx": camera.right.cx,
                "cy": camera.right.cy,
                "baseline_m": camera.right.baseline_m,
                "distortion": list(camera.right.distortion),
            },
        },
        "pipeline": {
            "detector": detector,
            "params": params or {},
            "chain": chain or [],
            "gate_mm": gate_mm,
            "frame_policy": frame_policy or {},
        },
    }


def stream_recording(
    recording,
    *,
    url: str,
    user: str,
    password: str,
    speed: float = 1.0,
    detector: str = "baseline",
    params: dict | None = None,
    chain: list | None = None,
    gate_mm: float = DEFAULT_LOCALIZATION.gate_m * 1000.0,
    frame_policy: dict | None = None,
    colour_format: str = "jpeg",
    name: str | None = None,
    timeout_s: float = 60.0,
) -> StreamReport:
    """Push `recording`'s frames to the console's live endpoint at `speed` times their recorded rate (each
    frame encoded as it is sent, colour as `colour_format`: "jpeg", the console's stored form, or "png")."""
    start = start_message(
        name=name or recording.name,
        structure=recording.structure,
        camera=recording.camera,
        detector=detector,
        params=params,
        chain=chain,
        gate_mm=gate_mm,
        frame_policy=frame_policy,
    )
    messages = ((frame.timestamp, encode_frame(frame, colour_format=colour_format)) for frame in recording.frames())
    return stream_messages(
        messages, start=start, url=url, user=user, password=password, speed=speed, timeout_s=timeout_s
    )


def stream_messages(
    messages: Iterable[tuple[float, bytes]],
    *,
    start: dict,
    url: str,
    user: str,
    password: str,
    speed: float = 1.0,
    timeout_s: float = 60.0,
) -> StreamReport:
    """Open a live session with `start` and send `messages` ((timestamp s, frame message) in order, as
    protocol.encode_frame makes them) at `speed` times the rate of their timestamps, then end it."""
    from websockets.exceptions import ConnectionClosed, InvalidStatus
    from websockets.sync.client import connect

    if speed <= 0:
        raise BadInput(f"--speed must be positive, not {speed}")
    cookie = _sign_in(url, user, password)
    report = StreamReport()
    sent_at: dict[int, float] = {}
    try:
        socket = connect(
            _websocket_url(url), additional_headers={"Cookie": f"iiw_session={cookie}"}, max_size=None, open_timeout=10
        )
    except (InvalidStatus, OSError) as error:
        raise BadInput(f"cannot open the live session at {url}: {error}") from None
    with socket:
        socket.send(json.dumps(start))
        started = json.loads(socket.recv(timeout=timeout_s))
        if started.get("type") != "started":
            raise BadInput(f"the console refused the session: {started.get('message', started)}")
        report.flight_id = started["flight_id"]
        done, playback_over = threading.Event(), threading.Event()

        def receive() -> None:
            try:
                while True:
                    message = json.loads(socket.recv())
                    kind = message.get("type")
                    now = time.monotonic()
                    if kind == "processed":
                        report.processed += 1
                        report.processed_while_playing += not playback_over.is_set()
                        sequence = message["sequence"]
                        report.latencies_s[sequence] = now - sent_at[sequence]
                        report.server_s[sequence] = message["server_ms"] / 1000.0
                        report.findings = message["findings"]
                    elif kind == "skipped":
                        report.skipped += 1
                        report.skipped_sequences.append(message["sequence"])
                    elif kind == "dropped":
                        report.dropped = message["dropped"]
                        report.dropped_sequences.append(message["sequence"])
                    elif kind == "rejected":
                        report.rejected += 1
                    elif kind in ("complete", "error"):
                        report.complete = message if kind == "complete" else None
                        report.error = message.get("message") if kind == "error" else None
                        return
            except (ConnectionClosed, TimeoutError):
                return
            finally:
                done.set()

        receiver = threading.Thread(target=receive, daemon=True)
        receiver.start()
        wall_start: float | None = None
        first_stamp = 0.0
        for timestamp, message in messages:
            if wall_start is None:
                wall_start, first_stamp = time.monotonic(), timestamp
            delay = wall_start + (timestamp - first_stamp) / speed - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            sent_at[report.sent] = time.monotonic()
            socket.send(message)
            report.sent += 1
        playback_over.set()
        socket.send(json.dumps({"type": "end"}))
        done.wait(timeout_s)
    if report.error:
        raise BadInput(f"the live session failed: {report.error}")
    if report.complete is None:
        raise BadInput(f"the console did not confirm the end of the session within {timeout_s:.0f} s")
    return report


def stream(args: argparse.Namespace) -> int:
    from iiw.pipelines.recordings import open_recording
    from iiw.server.recordings.cli import options_from

    user = args.user or os.environ.get("IIW_USER")
    password = os.environ.get("IIW_PASSWORD")
    if not user or password is None:
        raise BadInput("give the account to stream as: --user NAME (or IIW_USER) and the IIW_PASSWORD variable")
    recording = open_recording(args.path, format=args.format, intrinsics=args.intrinsics, options=options_from(args))
    report = stream_recording(
        recording,
        url=args.url,
        user=user,
        password=password,
        speed=args.speed,
        detector=args.detector,
        params=args.params,
        gate_mm=args.gate_mm,
        frame_policy=frame_policy_from(args),
        colour_format=args.colour,
        name=args.name,
    )
    latency = (report.complete or {}).get("latency_ms", {})
    slowest = max(report.latencies_s.values(), default=0.0)
    print(
        f"flight {report.flight_id}: sent {report.sent}, processed {report.processed}, skipped by the frame policy "
        f"{report.skipped}, dropped {report.dropped}, rejected {report.rejected}; {len(report.findings)} findings; "
        f"server latency median {latency.get('median')} ms, p95 {latency.get('p95')} ms; "
        f"slowest frame {slowest * 1000:.0f} ms",
        file=sys.stderr,
    )
    print(report.flight_id)
    return 0


def add_stream_command(command) -> None:
    """Register `iiw stream` with server.cli's `command` helper."""
    from iiw.server.cli_support import add_frame_policy_arguments, parse_json_object
    from iiw.server.recordings.cli import add_recording_arguments

    sub = command("stream", stream, "Replay a recording at its real rate as a live session to a running console.")
    add_recording_arguments(sub)
    sub.add_argument("--url", required=True, help="the console, e.g. http://127.0.0.1:8000")
    sub.add_argument("--user", help="account to stream as (default IIW_USER; password in IIW_PASSWORD)")
    sub.add_argument("--speed", type=float, default=1.0, help="replay rate relative to real time (default 1)")
    sub.add_argument("--name", help="flight name (default: the recording's)")
    sub.add_argument(
        "--colour",
        choices=("jpeg", "png"),
        default="jpeg",
        help="how colour images are sent: jpeg (default: as the console stores them, and quick to encode) or png",
    )
    sub.add_argument("--detector", default="baseline", help="registered detector to run (default baseline)")
    sub.add_argument("--params", type=parse_json_object, default={}, metavar="JSON", help="detector parameters")
    add_frame_policy_arguments(sub)
    gate_mm = DEFAULT_LOCALIZATION.gate_m * 1000.0
    sub.add_argument(
        "--gate-mm", type=float, default=gate_mm, help=f"duplicate-rejection distance in mm (default {gate_mm:g})"
    )
