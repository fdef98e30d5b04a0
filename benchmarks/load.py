"""Load benchmark: many simulated reviewers (async httpx, each signed in as its own inspector) triaging one flight
through a real `iiw serve` process while an `iiw ingest` of another recording runs beside it.

    nice -n 10 .venv/bin/python benchmarks/load.py [--reviewers 24] [--rounds 8] [--database-url URL]

Each reviewer loops `--rounds` times: list the flight's findings, open one, save a review of it (PATCH with the
version it read; a 409 from a concurrent save is reloaded and retried, as the console does), read its history.
Reports p50/p95/max latency per request kind and overall, throughput, 409 conflicts and errors (5xx, transport
errors, anything else unexpected), and checks afterwards that every save is in the history exactly once.
All traffic goes to 127.0.0.1; every loop is bounded. Writes benchmarks/results/load.json.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from datetime import date
from pathlib import Path

import httpx
from machine import machine_description

ROOT = Path(__file__).resolve().parents[1]
PASSWORD = "load-benchmark-password"
DISPOSITIONS = ["confirmed_crack", "scratch", "false_alarm", "needs_ndi", "dent"]
MAX_RETRIES = 20
DEADLINE_S = 600


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))]


class Tally:
    def __init__(self) -> None:
        self.latencies: dict[str, list[float]] = defaultdict(list)
        self.errors: list[str] = []
        self.conflicts = 0
        self.saves = 0

    async def call(
        self, kind: str, client: httpx.AsyncClient, method: str, url: str, **kwargs
    ) -> httpx.Response | None:
        started = time.perf_counter()
        try:
            response = await client.request(method, url, **kwargs)
        except httpx.HTTPError as error:
            self.errors.append(f"{kind}: {type(error).__name__}")
            return None
        self.latencies[kind].append(time.perf_counter() - started)
        if response.status_code >= 500 or response.status_code not in (200, 201, 204, 409):
            self.errors.append(f"{kind}: HTTP {response.status_code} {response.text[:120]}")
        return response


async def reviewer(number: int, *, base: str, flight_id: int, rounds: int, tally: Tally) -> None:
    rng = random.Random(number)
    async with httpx.AsyncClient(base_url=base, timeout=60) as client:
        login = await tally.call(
            "login", client, "POST", "/api/auth/login", json={"name": f"reviewer-{number}", "password": PASSWORD}
        )
        if login is None or login.status_code != 200:
            return
        client.headers["X-CSRF-Token"] = login.json()["csrf_token"]
        for _ in range(rounds):
            listed = await tally.call("list findings", client, "GET", f"/api/flights/{flight_id}/findings")
            if listed is None or listed.status_code != 200 or not listed.json():
                return
            # A few findings are shared by many reviewers, so concurrent saves really collide.
            finding_id = rng.choice(listed.json()[:4])["id"]
            for _ in range(MAX_RETRIES):
                opened = await tally.call("open finding", client, "GET", f"/api/findings/{finding_id}")
                if opened is None or opened.status_code != 200:
                    return
                saved = await tally.call(
                    "save review",
                    client,
                    "PATCH",
                    f"/api/findings/{finding_id}/review",
                    json={
                        "version": opened.json()["version"],
                        "disposition": rng.choice(DISPOSITIONS),
                        "notes": f"reviewer {number} at {time.time():.6f}",
                    },
                )
                if saved is not None and saved.status_code == 409:
                    tally.conflicts += 1
                    continue
                if saved is not None and saved.status_code == 200:
                    tally.saves += 1
                break
            await tally.call("history", client, "GET", f"/api/findings/{finding_id}/history")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reviewers", type=int, default=24)
    parser.add_argument("--rounds", type=int, default=8)
    parser.add_argument("--frames", type=int, default=8, help="frames of the reviewed flight")
    parser.add_argument("--ingest-frames", type=int, default=16, help="frames of the flight ingested meanwhile")
    parser.add_argument("--database-url", help="an empty database (default: SQLite in a temporary folder)")
    args = parser.parse_args()

    from sqlalchemy import func, select

    from iiw.pipelines.recordings import open_recording
    from iiw.server.auth.service import add_user
    from iiw.server.cli_commands import write_sample_flight
    from iiw.server.db import make_engine, session_factory, transaction, upgrade
    from iiw.server.flights.ingest import ingest_recording
    from iiw.server.models import ReviewEvent

    work = Path(tempfile.mkdtemp(prefix="iiw-load-"))
    url = args.database_url or f"sqlite:///{work / 'iiw.sqlite3'}"
    upgrade(url)
    engine = make_engine(url)
    factory = session_factory(engine)
    reviewed = write_sample_flight(work / "reviewed", trajectory="line", seed=2, frames=args.frames, layout="native")
    other = write_sample_flight(work / "other", trajectory="zigzag", seed=3, frames=args.ingest_frames, layout="native")
    flight_id = ingest_recording(factory, recording=open_recording(reviewed), data_dir=work / "data")
    with transaction(factory) as session:
        for number in range(args.reviewers):
            add_user(session, name=f"reviewer-{number}", role="inspector", password=PASSWORD)

    env = {k: v for k, v in os.environ.items() if not k.startswith("IIW_")}
    env.update(IIW_DATA_DIR=str(work / "data"), IIW_DATABASE_URL=url)
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    server = subprocess.Popen(
        [sys.executable, "-m", "iiw.server.cli", "serve", "--port", str(port)],
        env=env,
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    ingest = None
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                if httpx.get(base + "/api/health", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline or server.poll() is not None:
                raise SystemExit("the console did not start")
            time.sleep(0.3)
        ingest = subprocess.Popen(
            [sys.executable, "-m", "iiw.server.cli", "ingest", str(other)],
            env=env,
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        tally = Tally()
        started = time.perf_counter()

        async def everyone() -> None:
            await asyncio.wait_for(
                asyncio.gather(
                    *(
                        reviewer(n, base=base, flight_id=flight_id, rounds=args.rounds, tally=tally)
                        for n in range(args.reviewers)
                    )
                ),
                timeout=DEADLINE_S,
            )

        asyncio.run(everyone())
        elapsed = time.perf_counter() - started
        ingest_running_at_end = ingest.poll() is None
        ingest_code = ingest.wait(timeout=DEADLINE_S)
    finally:
        for process in (ingest, server):
            if process is not None and process.poll() is None:
                process.send_signal(signal.SIGTERM)
                process.wait(timeout=60)

    with factory() as session:
        events = session.scalar(select(func.count()).select_from(ReviewEvent).where(ReviewEvent.field == "notes"))
    engine.dispose()
    everything = [value for values in tally.latencies.values() for value in values]

    def summary(values: list[float]) -> dict:
        return {
            "requests": len(values),
            "p50_ms": round(1000 * percentile(values, 50), 1),
            "p95_ms": round(1000 * percentile(values, 95), 1),
            "max_ms": round(1000 * max(values), 1),
        }

    report = {
        "machine": machine_description(),
        "date": date.today().isoformat(),
        "load_average_1min_at_end": round(os.getloadavg()[0], 2),
        "database": "postgresql" if url.startswith("postgresql") else "sqlite",
        "reviewers": args.reviewers,
        "rounds": args.rounds,
        "seconds": round(elapsed, 1),
        "requests_per_s": round(len(everything) / elapsed, 1),
        "overall": summary(everything),
        "by_kind": {kind: summary(v) for kind, v in tally.latencies.items()},
        "saves": tally.saves,
        "conflicts_409_retried": tally.conflicts,
        "errors": len(tally.errors),
        "error_samples": tally.errors[:10],
        "every_save_in_history_once": events == tally.saves,
        "ingest_meanwhile": {
            "frames": args.ingest_frames,
            "exit_code": ingest_code,
            "still_running_when_reviewers_finished": ingest_running_at_end,
        },
    }
    out = ROOT / "benchmarks" / "results" / "load.json"
    out.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
