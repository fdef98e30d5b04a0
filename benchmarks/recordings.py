"""Recording readers and live sessions, measured.

1. Same findings in every format: the sample flight written as native, TUM, ROS 1, ROS 2 (SQLite and MCAP),
   RealSense .bag and .db3 and a stereo sequence is ingested; each finding's distance to the native flight's.
2. Flat memory: peak Python allocations while reading every frame of ROS 1 bags of 50 and 400 frames.
3. Live latency: the sample flight streamed at its recorded rate (10 Hz) and slower to a running console; per
   frame, the time from sending it to receiving its processed answer with the findings (and, of that, the time
   from its arrival to its commit on the server), the console running as `iiw serve` in its own process;
   frames dropped; the machine's load average before and after,
   since on a shared machine the wall-clock latency is mostly the wait for a core.
4. Live frame cost: what one live frame costs the console on its own (decoding, processing, fusion, commit),
   and per stage under cProfile.

    .venv/bin/python benchmarks/recordings.py [--frames 12] [--out benchmarks/results/recordings.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import tracemalloc
from datetime import date
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from console_process import serve  # noqa: E402
from machine import machine_description  # noqa: E402

from iiw.pipelines.frames import CameraModel, Frame  # noqa: E402
from iiw.pipelines.recordings import open_recording, write_recording  # noqa: E402
from iiw.pipelines.recordings.file_writers import write_ros_bag  # noqa: E402
from iiw.pipelines.recordings.writers import write_native, write_tum  # noqa: E402
from iiw.pipelines.sample import generate_flight  # noqa: E402
from iiw.pipelines.sample.options import RenderOptions  # noqa: E402
from iiw.server.config import Settings  # noqa: E402
from iiw.server.db import make_engine, session_factory, upgrade  # noqa: E402
from iiw.server.findings.service import export_json  # noqa: E402
from iiw.server.flights.ingest import ingest_recording  # noqa: E402
from iiw.server.flights.service import get_flight  # noqa: E402

LAYOUTS = {
    "tum": "tum",
    "ros1": "flight.bag",
    "ros2": "ros2",
    "ros2-mcap": "mcap",
    "realsense-bag": "d455.bag",
    "realsense-db3": "d455.db3",
    "stereo": "stereo",
}


def _settings(root: Path) -> Settings:
    root.mkdir(parents=True, exist_ok=True)
    url = f"sqlite:///{root / 'iiw.sqlite3'}"
    upgrade(url)
    return Settings(data_dir=root / "data", database_url=url)


def _ingest(settings: Settings, path: Path) -> list[dict]:
    factory = session_factory(make_engine(settings.resolved_database_url))
    flight_id = ingest_recording(factory, recording=open_recording(path), data_dir=settings.data_dir)
    with factory() as session:
        return export_json(session, flight=get_flight(session, flight_id))["findings"]


def _nearest_mm(found: list[dict], reference: list[dict]) -> list[float]:
    theirs = np.array([f["position"] for f in reference])
    return [float(np.linalg.norm(theirs - f["position"], axis=1).min() * 1000.0) for f in found]


def same_findings(root: Path, frames: int) -> dict:
    flight = generate_flight(trajectory="line", seed=0, frames=frames, options=RenderOptions(stereo_baseline_m=0.1))
    native = write_native(
        root / "native",
        name=flight.name,
        structure=flight.structure,
        camera=flight.camera,
        frames=flight.frames(),
        ground_truth=flight.ground_truth,
    )
    reference = _ingest(_settings(root / "db-native"), native)
    out = {"frames": frames, "native_findings": len(reference), "formats": {}}
    for layout, name in LAYOUTS.items():
        path = (
            write_tum(root / name, camera=flight.camera, frames=flight.frames(), ground_truth=None)
            if layout == "tum"
            else write_recording(root / name, layout=layout, camera=flight.camera, frames=flight.frames())
        )
        started = time.perf_counter()
        found = _ingest(_settings(root / f"db-{layout}"), path)
        distances = _nearest_mm(found, reference)
        out["formats"][layout] = {
            "findings": len(found),
            "max_distance_mm": round(max(distances), 3),
            "mean_distance_mm": round(float(np.mean(distances)), 3),
            "ingest_s": round(time.perf_counter() - started, 2),
        }
        print(layout, out["formats"][layout], flush=True)
    return out


def flat_memory(root: Path) -> dict:
    camera = CameraModel(fx=300.0, fy=300.0, cx=159.5, cy=119.5, width=320, height=240)
    rng = np.random.default_rng(0)
    colour = rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)
    depth = np.full((240, 320), 1.0, np.float32)
    out = {"frame_bytes": colour.nbytes + depth.nbytes * 2}
    for count in (50, 400):
        frames = (
            Frame(index=i, timestamp=0.1 * i, colour=colour, depth=depth, body_to_world=np.eye(4)) for i in range(count)
        )
        path = write_ros_bag(root / f"long{count}.bag", camera=camera, frames=frames, version=1)
        recording = open_recording(path)
        tracemalloc.start()
        for _ in recording.frames():
            pass
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        out[f"{count}_frames"] = {"file_mb": round(path.stat().st_size / 2**20, 1), "peak_mb": round(peak / 2**20, 2)}
        print(count, out[f"{count}_frames"], flush=True)
    return out


# What each stage of a live frame costs, by the function that does it (cProfile cumulative time).
LIVE_STAGES = {
    "detector": ("registry.py", "run"),
    "localization": ("processing.py", "locate"),
    "fusion": ("fusion.py", "add_frame"),
    "decoding": ("protocol.py", "decode_message"),
    "finding rows": ("service.py", "_write_findings"),
}


def live_frame_cost(root: Path, frames: int) -> dict:
    """Seconds one live frame costs the console (LiveSession.add_frame after decoding, no network), median over
    the flight; then the same frames again under cProfile, per stage."""
    import cProfile
    import pstats

    from iiw.pipelines.flight import PipelineChoice
    from iiw.server.live.protocol import decode_message, encode_frame
    from iiw.server.live.service import start_session

    flight = generate_flight(trajectory="line", seed=0, frames=frames)
    messages = [encode_frame(frame) for frame in flight.frames()]
    settings = _settings(root / "db-cost")
    factory = session_factory(make_engine(settings.resolved_database_url))

    def session():
        return start_session(
            factory,
            data_dir=settings.data_dir,
            name=f"cost {time.monotonic()}",
            structure=flight.structure,
            camera=flight.camera,
            choice=PipelineChoice(),
        )

    def add(live, message):
        frame, parts = decode_message(message, camera=live.camera, index=live.next_index)
        live.add_frame(frame, parts=parts)

    live, seconds = session(), []
    for message in messages:
        start = time.perf_counter()
        add(live, message)
        seconds.append(time.perf_counter() - start)
    live, profile = session(), cProfile.Profile()
    profile.enable()
    for message in messages:
        add(live, message)
    profile.disable()
    stats = pstats.Stats(profile).stats
    profiled = {
        stage: sum(
            entry[3] for (file, _, name), entry in stats.items() if file.endswith(f"/{suffix}") and name == function
        )
        / len(messages)
        for stage, (suffix, function) in LIVE_STAGES.items()
    }
    out = {
        "frames": frames,
        "median_s": round(float(np.median(seconds[1:])), 3),
        "profiled_s": {stage: round(value, 3) for stage, value in profiled.items()},
    }
    print(out, flush=True)
    return out


def live_latency(root: Path, frames: int) -> dict:
    from iiw.server.auth.service import add_user
    from iiw.server.db import transaction
    from iiw.server.live.cli import stream_recording

    flight = generate_flight(trajectory="line", seed=0, frames=frames)
    path = write_native(
        root / "live-native",
        name=flight.name,
        structure=flight.structure,
        camera=flight.camera,
        frames=flight.frames(),
        ground_truth=flight.ground_truth,
    )
    settings = _settings(root / "db-live")
    with transaction(session_factory(make_engine(settings.resolved_database_url))) as session:
        add_user(session, name="bench", role="inspector", password="benchmark password 7")
    port = 8765
    # The console in its own process, as on a ground station: the vehicle's encoding must not take its GIL.
    console = serve(settings.data_dir, settings.resolved_database_url, port, viser_port=8766)
    out = {"load_average_before": [round(v, 2) for v in os.getloadavg()]}
    try:
        for speed in (1.0, 0.5, 0.25):
            report = stream_recording(
                open_recording(path),
                url=f"http://127.0.0.1:{port}",
                user="bench",
                password="benchmark password 7",
                speed=speed,
                name=f"live x{speed}",
            )
            latencies = sorted(report.latencies_s.values())
            out[f"speed_{speed}"] = {
                "rate_hz": 10 * speed,
                "sent": report.sent,
                "processed": report.processed,
                "dropped": report.dropped,
                "median_latency_s": round(float(np.median(latencies)), 3),
                "median_server_s": round(float(np.median(list(report.server_s.values()))), 3),
                "max_latency_s": round(latencies[-1], 3),
                "within_1s": sum(latency <= 1.0 for latency in latencies),
                "processed_while_playing": report.processed_while_playing,
                "findings": len(report.findings),
            }
            print(speed, out[f"speed_{speed}"], flush=True)
    finally:
        console.terminate()
        console.wait(timeout=20)
    out["load_average_after"] = [round(v, 2) for v in os.getloadavg()]
    return out


PARTS = {
    "same_findings": same_findings,
    "flat_memory": lambda root, _frames: flat_memory(root),
    "live_latency": live_latency,
    "live_frame_cost": live_frame_cost,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--parts", nargs="+", default=list(PARTS), choices=list(PARTS), help="what to measure")
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("results") / "recordings.json")
    args = parser.parse_args()
    # Parts not measured this time keep their earlier figures.
    summary = json.loads(args.out.read_text()) if args.out.is_file() else {}
    with tempfile.TemporaryDirectory() as tmp:
        for part in args.parts:
            summary[part] = PARTS[part](Path(tmp), args.frames)
            summary[part]["date"] = date.today().isoformat()
            summary[part]["machine"] = machine_description()
    args.out.write_text(json.dumps(summary, indent=2) + "\n")
    print(args.out)


if __name__ == "__main__":
    main()
