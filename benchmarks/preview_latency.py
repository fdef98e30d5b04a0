"""Preview latency benchmark: POST /api/flights/{id}/frames/{index}/preview over HTTP, per filter, at 1280x720.

    nice -n 10 .venv/bin/python benchmarks/preview_latency.py [--requests 60] [--quick]

A 1280x720 stereo flight (the sample flight's frames, resized, with right images shifted by 6 px) is ingested
into a fresh database; the console then runs as `iiw serve` (uvicorn) in its own process, and this script signs in
and sends, for each registered filter alone (and for no filter), `--requests` previews of the same frame, each
with a slider value changed as a drag would, one after another (the browser sends one at a time). Reported: the
median and 95th percentile of the round trip as the client sees it, the server's own stage timings and the CPU
time the server process spent per preview (which other work on the machine does not inflate). Then each
filter alone, in this process on the same decoded frame: frames per second. Writes
benchmarks/results/preview_latency.json; the load average is recorded, since other work on the machine slows
every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import dataclass
from datetime import date
from pathlib import Path

import cv2
import httpx
import numpy as np
from console_process import serve
from machine import machine_description

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from iiw.pipelines import registry  # noqa: E402
from iiw.pipelines.frames import CameraModel, Frame  # noqa: E402
from iiw.pipelines.sample import generate_flight  # noqa: E402
from iiw.server.enhance.buffers import keep_freed_image_buffers  # noqa: E402

WIDTH, HEIGHT = 1280, 720
FRAMES = 3
PASSWORD = "benchmark-password"
# The parameter each filter's requests sweep, as a slider drag would, over its range.
SWEPT = {
    "high_frequency_emphasis": "high_pass_gain",
    "stereo_emphasis": "high_pass_gain",
    "augmented_stereo_emphasis": "depth_offset_px",
    "unsharp_mask": "amount",
    "clahe": "clip_limit",
    "disparity_adjust": "horizontal_px",
    "stereo_view": "mode",
}


@dataclass(frozen=True)
class StereoRecording:
    """The sample flight's first frames at 1280x720 with a right image each: what ingest reads from a recording."""

    pairs: list[tuple[np.ndarray, np.ndarray]]
    name: str = "preview-benchmark"
    path: Path = Path("/benchmark")
    format: str = "benchmark"

    @property
    def structure(self) -> dict:
        return {"kind": "aircraft", "identifier": "BENCH"}

    @property
    def camera(self) -> CameraModel:
        return CameraModel(fx=900.0, fy=900.0, cx=WIDTH / 2, cy=HEIGHT / 2, width=WIDTH, height=HEIGHT)

    @property
    def frame_count(self) -> int:
        return len(self.pairs)

    def frames(self):
        for index, (left, right) in enumerate(self.pairs):
            yield Frame(
                index=index, timestamp=0.1 * index, colour=left, depth=None, body_to_world=np.eye(4), right=right
            )


def build_flight(data_dir: Path, database_url: str) -> int:
    from iiw.server.auth.service import add_user
    from iiw.server.db import make_engine, session_factory, transaction, upgrade
    from iiw.server.flights.ingest import ingest_recording

    upgrade(database_url)
    factory = session_factory(make_engine(database_url))
    sample = generate_flight(trajectory="line", seed=0, frames=FRAMES)
    pairs = []
    for frame in sample.frames():
        left = cv2.resize(frame.colour, (WIDTH, HEIGHT), interpolation=cv2.INTER_LINEAR)
        pairs.append((left, np.ascontiguousarray(np.roll(left, -6, axis=1))))
    flight_id = ingest_recording(factory, recording=StereoRecording(pairs), data_dir=data_dir)
    with transaction(factory) as session:
        add_user(session, name="bench", role="inspector", password=PASSWORD)
    return flight_id


def swept_params(name: str, step: int) -> dict:
    """The filter's defaults with its swept parameter moved to position `step` of a drag across its range."""
    if name is None:
        return {}
    field = registry.get("filter", name).schema()["properties"][SWEPT[name]]
    if "enum" in field:
        return {SWEPT[name]: field["enum"][step % len(field["enum"])]}
    low, high = field["minimum"], field["maximum"]
    value = low + (high - low) * ((step * 7) % 20 + 1) / 21
    return {SWEPT[name]: round(value) if field.get("type") == "integer" else value}


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process `pid` so far (Linux /proc), seconds."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def measure_http(client: httpx.Client, *, server_pid: int, flight_id: int, name: str | None, requests: int) -> dict:
    times, stages = [], {}
    cpu_start = None
    for step in range(requests + 5):
        if step == 5:
            cpu_start = cpu_seconds(server_pid)
        chain = [] if name is None else [{"name": name, "params": swept_params(name, step)}]
        started = time.perf_counter()
        response = client.post(f"/api/flights/{flight_id}/frames/1/preview", json={"chain": chain, "format": "jpeg"})
        elapsed = time.perf_counter() - started
        response.raise_for_status()
        if step < 5:
            continue  # warm-up: the frame's first decode, the first call of each OpenCV routine
        times.append(elapsed * 1000.0)
        for part in response.headers["server-timing"].split(","):
            stage, duration = part.strip().split(";dur=")
            stages.setdefault(stage, []).append(float(duration))
    return {
        "median_ms": round(float(np.median(times)), 1),
        "p95_ms": round(float(np.percentile(times, 95)), 1),
        "max_ms": round(max(times), 1),
        "requests": len(times),
        # What a preview costs the server, whatever else the machine is doing: on an idle machine the round trip
        # approaches this (less, as OpenCV uses both cores).
        "server_cpu_ms_per_request": round((cpu_seconds(server_pid) - cpu_start) * 1000.0 / len(times), 1),
        "server_median_ms": {k: round(float(np.median(v)), 2) for k, v in stages.items()},
    }


def measure_fps(name: str, left: np.ndarray, right: np.ndarray, *, seconds: float) -> float:
    entry = registry.get("filter", name)
    params = entry.validate({})
    inputs = {"right": right} if entry.inputs else {}
    entry.run(left, params, **inputs)
    count, started = 0, time.perf_counter()
    while time.perf_counter() - started < seconds:
        entry.run(left, params, **inputs)
        count += 1
    return count / (time.perf_counter() - started)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=60, help="measured previews per filter (default 60)")
    parser.add_argument("--quick", action="store_true", help="15 previews per filter, 1 s per FPS figure")
    parser.add_argument(
        "--only",
        action="append",
        metavar="FILTER",
        help="measure just this filter (repeat); prints, and writes no results file",
    )
    parser.add_argument("--port", type=int, default=8771)
    args = parser.parse_args()
    requests = 15 if args.quick else args.requests
    names = [None] + [e.name for e in registry.entries("filter") if not args.only or e.name in args.only]
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as scratch:
        data_dir = Path(scratch) / "data"
        database_url = f"sqlite:///{Path(scratch) / 'iiw.sqlite3'}"
        flight_id = build_flight(data_dir, database_url)
        server = serve(data_dir, database_url, args.port)
        try:
            with httpx.Client(base_url=f"http://127.0.0.1:{args.port}", timeout=60) as client:
                client.post("/api/auth/login", json={"name": "bench", "password": PASSWORD}).raise_for_status()
                client.headers["X-CSRF-Token"] = client.cookies.get("iiw_csrf", "")
                latency = {
                    name or "none": measure_http(
                        client, server_pid=server.pid, flight_id=flight_id, name=name, requests=requests
                    )
                    for name in names
                }
        finally:
            server.terminate()
            server.wait(timeout=30)
        from iiw.server.frames.storage import load_colour

        folder = next((data_dir / "flights").iterdir()).name
        left = load_colour(data_dir, f"flights/{folder}/frames/000001.jpg")
        right = load_colour(data_dir, f"flights/{folder}/frames/000001_right.jpg")
    keep_freed_image_buffers()  # as the server does, so the figures are the server's
    fps = {name: round(measure_fps(name, left, right, seconds=1.0 if args.quick else 3.0), 1) for name in names[1:]}
    result = {
        "date": date.today().isoformat(),
        "machine": machine_description(),
        "load_average_1min": {"before": round(load_before[0], 2), "after": round(os.getloadavg()[0], 2)},
        "frame": f"{WIDTH}x{HEIGHT} RGB, JPEG out",
        "requests_per_filter": requests,
        "http_latency": latency,
        "filter_fps": fps,
        "target": "high_frequency_emphasis p95 <= 40 ms",
    }
    if "high_frequency_emphasis" in latency:
        result["target_met"] = latency["high_frequency_emphasis"]["p95_ms"] <= 40.0
    if not args.only:  # a partial run is for a look, not for the record
        (ROOT / "benchmarks" / "results" / "preview_latency.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
