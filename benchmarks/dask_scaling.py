"""Dask scale-out benchmark: one flight's stored frames processed in-process, then on a local Dask cluster of 1 and
2 worker processes (one thread each), through the same executor the console uses (server.executor).

    nice -n 10 .venv/bin/python benchmarks/dask_scaling.py [--frames 12] [--chunk 2]

Renders a sample flight, ingests it into a temporary SQLite database, then times executor.process over all stored
frames (load from shared storage, filter chain, detector, localization; the coordinator's database writes are not
part of it) and checks every run gives the same detections. Writes benchmarks/results/dask_scaling.json.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from datetime import date
from pathlib import Path

from machine import machine_description

ROOT = Path(__file__).resolve().parents[1]
CHAIN = ({"name": "clahe", "params": {}},)


def signature(results) -> list:
    return [[(d.kind, tuple(int(v) for v in d.bbox)) for d in r.detections] for r in results]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--chunk", type=int, default=2, help="frames per Dask task")
    args = parser.parse_args()

    from distributed import Client, LocalCluster

    from iiw.pipelines.flight import PipelineChoice
    from iiw.pipelines.recordings import open_recording
    from iiw.server.cli_commands import write_sample_flight
    from iiw.server.db import make_engine, session_factory, upgrade
    from iiw.server.executor.service import DaskExecutor, InProcessExecutor
    from iiw.server.executor.storage import FrameStorage, StoredFrame
    from iiw.server.flights.cameras import camera_model
    from iiw.server.flights.ingest import ingest_recording
    from iiw.server.models import Flight

    work = Path(tempfile.mkdtemp(prefix="iiw-dask-bench-"))
    recording = write_sample_flight(work / "flight", trajectory="zigzag", seed=5, frames=args.frames, layout="native")
    url = f"sqlite:///{work / 'iiw.sqlite3'}"
    upgrade(url)
    factory = session_factory(make_engine(url))
    flight_id = ingest_recording(factory, recording=open_recording(recording), data_dir=work / "data")
    with factory() as session:
        flight = session.get(Flight, flight_id)
        frames = [StoredFrame.of(row) for row in flight.frames]
        camera = camera_model(flight.camera)
    storage = FrameStorage(str(work / "data"))
    pipeline = PipelineChoice(chain=CHAIN).resolve()

    def timed(executor) -> tuple[float, list]:
        started = time.perf_counter()
        results = list(executor.process(frames, pipeline=pipeline, camera=camera))
        return time.perf_counter() - started, results

    rows = []
    seconds, reference = timed(InProcessExecutor(storage))
    rows.append({"executor": "inprocess", "workers": 0, "seconds": round(seconds, 2)})
    for workers in (1, 2):
        with (
            LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
            Client(cluster) as client,
        ):
            executor = DaskExecutor(storage, client=client, chunk_frames=args.chunk)
            timed(executor)  # warm-up: each worker process imports OpenCV and the pipelines once
            seconds, results = timed(executor)
        assert signature(results) == signature(reference), f"{workers} worker(s) found something else"
        rows.append({"executor": "dask", "workers": workers, "seconds": round(seconds, 2)})
    base = rows[1]["seconds"]
    for row in rows:
        row["frames_per_s"] = round(len(frames) / row["seconds"], 2)
        if row["executor"] == "dask":
            row["speedup_vs_1_worker"] = round(base / row["seconds"], 2)
    report = {
        "machine": machine_description(),
        "date": date.today().isoformat(),
        "load_average_1min_at_end": round(os.getloadavg()[0], 2),
        "frames": len(frames),
        "chunk_frames": args.chunk,
        "chain": list(CHAIN),
        "detector": "baseline",
        "same_detections": True,
        "runs": rows,
    }
    out = ROOT / "benchmarks" / "results" / "dask_scaling.json"
    out.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
