"""Live latency benchmark: a 30 Hz 848x480 RGB-D sample flight replayed to a real console over the live protocol.

    nice -n 5 .venv/bin/python benchmarks/live_latency.py [--seconds 20] [--seed 1] [--workers 2] [--quick]

The sample renderer (pipelines/sample, a development seed, never 9001+) draws a 30 Hz zigzag flight, written as
a native recording. Its frames are encoded as live frame messages beforehand (colour JPEG as the console stores
it, depth as a millimetre PNG), so the vehicle side costs the machine almost nothing while it plays. The console
runs as `iiw serve` in its own process; this script signs in as a vehicle and sends the messages at 30 Hz
(`iiw stream`'s code, server/live/cli.py). Reported: the latency of each frame the frame policy picked, from its
arrival to its findings' commit (the server's figure) and from its sending to the answer (the vehicle's), median,
95th percentile and maximum; frames processed, skipped by the policy, dropped and rejected; the console's CPU
time per frame, its worker processes' included (which other work on the machine does not inflate). Then the same
recording is ingested with the same frame policy, and its findings compared with the completed live flight's: a
live flight must equal its ingest.
Writes benchmarks/results/live_latency.json. Other work on the machine slows every figure (the load average is
recorded), so on a shared machine the latencies are upper bounds.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

import numpy as np
from console_process import serve
from machine import machine_description

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from iiw.pipelines.flight import PipelineChoice  # noqa: E402
from iiw.pipelines.recordings import open_recording  # noqa: E402
from iiw.pipelines.recordings.writers import write_native  # noqa: E402
from iiw.pipelines.sample import generate_flight  # noqa: E402
from iiw.pipelines.sample.options import RenderOptions  # noqa: E402
from iiw.pipelines.sample.variation import Variation  # noqa: E402
from iiw.server.live.cli import start_message, stream_messages  # noqa: E402
from iiw.server.live.protocol import encode_frame  # noqa: E402

RATE_HZ = 30.0
HELD_OUT_SEEDS = 9001  # seeds from here on are for measuring detection quality only, never used here
USER, PASSWORD = "vehicle", "benchmark-vehicle-password"
LATENCY_TARGET_MS = 500.0


def render(out: Path, *, seed: int, seconds: float, randomise: bool) -> Path:
    """The 30 Hz zigzag sample flight of `seconds` (randomise: its panel, lighting and noise drawn from `seed`),
    written as a native recording in `out`."""
    flight = generate_flight(
        trajectory="zigzag",
        seed=seed,
        frames=round(seconds * RATE_HZ),
        options=RenderOptions(frame_rate_hz=RATE_HZ),
        variation=Variation.draw(seed) if randomise else None,
    )
    return write_native(
        out,
        name=flight.name,
        structure=flight.structure,
        camera=flight.camera,
        frames=flight.frames(),
        ground_truth=flight.ground_truth,
    )


def encode_messages(recording, out: Path) -> list[tuple[float, Path]]:
    """Each frame's live message in a file of its own (they are read back as they are sent): (timestamp, path)."""
    out.mkdir(parents=True)
    messages = []
    for frame in recording.frames():
        path = out / f"{frame.index:06d}.bin"
        path.write_bytes(encode_frame(frame, colour_format="jpeg"))
        messages.append((frame.timestamp, path))
    return messages


def cpu_seconds(pid: int) -> float:
    """User + system CPU time so far (Linux /proc), seconds, of process `pid` and its children (the session's
    worker processes): those still running and those it has waited for."""

    def stat(path: Path) -> list[str]:
        return path.read_text().rsplit(")", 1)[1].split()

    own = stat(Path(f"/proc/{pid}/stat"))
    ticks = sum(int(v) for v in own[11:15])  # utime, stime, cutime, cstime
    for path in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat(path)
        except OSError:  # gone meanwhile
            continue
        if int(fields[1]) == pid:
            ticks += int(fields[11]) + int(fields[12])
    return ticks / os.sysconf("SC_CLK_TCK")


def percentiles_ms(seconds: list[float]) -> dict:
    if not seconds:
        return {"median_ms": None, "p95_ms": None, "max_ms": None}
    values = np.asarray(seconds) * 1000.0
    return {
        "median_ms": round(float(np.median(values)), 1),
        "p95_ms": round(float(np.percentile(values, 95)), 1),
        "max_ms": round(float(values.max()), 1),
    }


def findings_of(database_url: str, flight_id: int) -> list[dict]:
    from iiw.server.db import make_engine, session_factory
    from iiw.server.findings.service import export_json
    from iiw.server.flights.service import get_flight

    with session_factory(make_engine(database_url))() as session:
        return export_json(session, flight=get_flight(session, flight_id), include_weak=True)["findings"]


def compare(live: list[dict], ingested: list[dict]) -> dict:
    """How far the live flight's findings are from its ingest's: counts, each ingest finding's distance to the
    nearest live one of its kind, and whether the two are the same findings (kind, position, observations)."""

    def key(finding: dict) -> tuple:
        return finding["kind"], tuple(round(v, 5) for v in finding["position"]), finding["observations"]

    distances = [
        min(
            (float(np.linalg.norm(np.subtract(f["position"], g["position"]))) for f in live if f["kind"] == g["kind"]),
            default=float("inf"),
        )
        for g in ingested
    ]
    return {
        "live_findings": len(live),
        "ingest_findings": len(ingested),
        "max_distance_mm": round(max(distances, default=0.0) * 1000.0, 3),
        "identical": sorted(map(key, live)) == sorted(map(key, ingested)),
    }


def ingest(database_url: str, data_dir: Path, recording, frame_policy: dict) -> tuple[int, float]:
    from iiw.server.db import make_engine, session_factory
    from iiw.server.flights.ingest import ingest_recording

    started = time.perf_counter()
    flight_id = ingest_recording(
        session_factory(make_engine(database_url)),
        recording=recording,
        data_dir=data_dir,
        choice=PipelineChoice(frame_policy=frame_policy),
        name="ingest of the live flight's recording",
    )
    return flight_id, time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="length of the flight (default 20 s)")
    parser.add_argument(
        "--seed", type=int, default=1, help=f"sample flight seed (a development one, < {HELD_OUT_SEEDS})"
    )
    parser.add_argument("--workers", type=int, default=2, help="IIW_LIVE_WORKERS of the console (default 2)")
    parser.add_argument(
        "--frame-policy",
        type=json.loads,
        default={"mode": "coverage"},
        metavar="JSON",
        help='FramePolicyParams of the session and the ingest (default {"mode": "coverage"}: every frame at 30 Hz '
        "is more than two cores process)",
    )
    parser.add_argument(
        "--randomise", action="store_true", help="a randomised flight (iiw sample-flight --randomise) of --seed"
    )
    parser.add_argument("--quick", action="store_true", help="a 6 s flight; prints, and writes no results file")
    parser.add_argument("--port", type=int, default=8772)
    args = parser.parse_args()
    if not 0 <= args.seed < HELD_OUT_SEEDS:
        parser.error(f"--seed must be a development seed, 0 to {HELD_OUT_SEEDS - 1}")
    seconds = 6.0 if args.quick else args.seconds
    from iiw.server.auth.service import add_user
    from iiw.server.db import make_engine, session_factory, transaction, upgrade

    with tempfile.TemporaryDirectory() as scratch:
        scratch_dir = Path(scratch)
        print(f"rendering {seconds:g} s at {RATE_HZ:g} Hz...", file=sys.stderr)
        recording = open_recording(
            render(scratch_dir / "recording", seed=args.seed, seconds=seconds, randomise=args.randomise)
        )
        messages = encode_messages(recording, scratch_dir / "messages")
        data_dir = scratch_dir / "data"
        database_url = f"sqlite:///{scratch_dir / 'iiw.sqlite3'}"
        upgrade(database_url)
        with transaction(session_factory(make_engine(database_url))) as session:
            add_user(session, name=USER, role="inspector", password=PASSWORD)
        load_before = os.getloadavg()
        server = serve(
            data_dir,
            database_url,
            args.port,
            viser_port=args.port + 200,
            settings={"IIW_LIVE_WORKERS": str(args.workers)},
            start_timeout_s=300.0,
        )
        try:
            cpu_start = cpu_seconds(server.pid)
            start = start_message(
                name=recording.name,
                structure=recording.structure,
                camera=recording.camera,
                frame_policy=args.frame_policy,
            )
            print(f"replaying {len(messages)} frames...", file=sys.stderr)
            report = stream_messages(
                ((stamp, path.read_bytes()) for stamp, path in messages),
                start=start,
                url=f"http://127.0.0.1:{args.port}",
                user=USER,
                password=PASSWORD,
                timeout_s=600.0,
            )
            server_cpu_s = cpu_seconds(server.pid) - cpu_start
        finally:
            server.terminate()
            try:
                server.wait(timeout=60)
            except subprocess.TimeoutExpired:  # a session still draining its queue holds the shutdown up
                server.kill()
                server.wait(timeout=30)
        load_after = os.getloadavg()
        assert report.flight_id is not None  # stream_messages raised otherwise
        live_findings = findings_of(database_url, report.flight_id)
        print("ingesting the same recording...", file=sys.stderr)
        ingested, ingest_s = ingest(database_url, data_dir, recording, args.frame_policy)
        comparison = compare(live_findings, findings_of(database_url, ingested))
    server_latency = percentiles_ms(list(report.server_s.values()))
    results = {
        "date": date.today().isoformat(),
        "machine": machine_description(),
        "flight": {
            "trajectory": "zigzag",
            "seed": args.seed,
            "randomised": args.randomise,
            "seconds": seconds,
            "rate_hz": RATE_HZ,
            "size": f"{recording.camera.width}x{recording.camera.height}",
            "frames": report.sent,
        },
        "console": {"live_workers": args.workers, "frame_policy": args.frame_policy},
        "frames": {
            "sent": report.sent,
            "processed": report.processed,
            "skipped_by_policy": report.skipped,
            "dropped": report.dropped,
            "rejected": report.rejected,
            "processed_while_playing": report.processed_while_playing,
        },
        "latency": {
            "arrival_to_commit": server_latency,
            "sent_to_answer": percentiles_ms(list(report.latencies_s.values())),
            "target_median_ms": LATENCY_TARGET_MS,
            "median_within_target": server_latency["median_ms"] is not None
            and server_latency["median_ms"] < LATENCY_TARGET_MS,
        },
        "console_cpu_ms_per_frame": round(server_cpu_s * 1000.0 / max(report.sent, 1), 1),
        "live_vs_ingest": {**comparison, "ingest_s": round(ingest_s, 1)},
        "load_average": {"before": [round(v, 2) for v in load_before], "after": [round(v, 2) for v in load_after]},
        "note": "figures from a shared machine are upper bounds: other work slows the console",
    }
    print(json.dumps(results, indent=2))
    if not args.quick:
        out = ROOT / "benchmarks" / "results" / "live_latency.json"
        out.write_text(json.dumps(results, indent=2) + "\n")
        print(f"wrote {out.relative_to(ROOT)}", file=sys.stderr)


if __name__ == "__main__":
    main()
