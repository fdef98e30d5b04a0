"""Localization benchmark: sample flights rendered in the TUM layout, ingested with --format tum and --intrinsics,
scored against their ground truth (recall within 150 mm, mean 3D error, per-axis RMSE, extra findings, speed).

    .venv/bin/python benchmarks/localization.py [--seeds 100 101 102] [--frames 40]

Two fusion variants: the ACIS duplicate rejection exactly as published, and IIW's default, which also keeps
apart the detections of one frame. Seeds from 100 up are kept for evaluation: nothing was tuned on them.
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from datetime import date
from pathlib import Path

import numpy as np
from machine import machine_description

from pipelines.geometry.evaluation import score_localization, visible_defects
from pipelines.recordings import open_recording
from pipelines.sample import SAMPLE_CAMERA
from server.cli_commands import write_sample_flight
from server.db import make_engine, session_factory, upgrade
from server.findings.service import export_json
from server.flights.ingest import PipelineChoice, ingest_recording
from server.flights.service import get_flight

GATE_M = 0.15
VARIANTS = {
    "ACIS as published": PipelineChoice(keep_same_frame_apart=False),
    "IIW default": PipelineChoice(),
}


def run_flight(root: Path, *, trajectory: str, seed: int, frames: int) -> list[dict]:
    """Render one flight, ingest it once per variant, and score each."""
    recording_dir = write_sample_flight(root / f"{trajectory}-{seed}", trajectory=trajectory, seed=seed,
                                        frames=frames, layout="tum")
    intrinsics = (SAMPLE_CAMERA.fx, SAMPLE_CAMERA.fy, SAMPLE_CAMERA.cx, SAMPLE_CAMERA.cy)
    recording = open_recording(recording_dir, format="tum", intrinsics=intrinsics)
    poses = [f.camera_to_world(recording.camera) for f in recording.frames()]
    cracks = [d for d in recording.ground_truth["defects"] if d["kind"] == "crack"]
    shown = visible_defects(cracks, camera=recording.camera, camera_to_world=poses)
    truth = np.array([d["position"] for d in cracks])
    url = f"sqlite:///{root / f'{trajectory}-{seed}.sqlite3'}"
    upgrade(url)
    factory = session_factory(make_engine(url))
    rows = []
    for variant, choice in VARIANTS.items():
        started = time.perf_counter()
        flight_id = ingest_recording(factory, recording=recording, data_dir=root / "data", choice=choice)
        seconds = time.perf_counter() - started
        with factory() as session:
            findings = export_json(session, flight=get_flight(session, flight_id))["findings"]
        crack_findings = [f["position"] for f in findings if f["kind"] == "crack"]
        score = score_localization(crack_findings, [d["position"] for d in shown], gate_m=GATE_M)
        missed = [d for d, found in zip(shown, score.truth_matched) if not found]
        # A missed crack with another crack closer than the gate was most likely fused into it.
        beside_another = sum(
            int(np.sum(np.linalg.norm(truth - np.asarray(d["position"]), axis=1) < GATE_M) > 1) for d in missed
        )
        rows.append({
            "variant": variant, "trajectory": trajectory, "seed": seed, "frames": recording.frame_count,
            "cracks_shown": len(shown), "found": score.matched, "recall": score.recall,
            "mean_error_mm": score.mean_error_m * 1000, "rmse_xyz_mm": [float(v) * 1000 for v in score.rmse_xyz_m],
            "extra_findings": score.unmatched_findings, "missed_within_gate_of_another_crack": beside_another,
            "seconds_per_frame": seconds / recording.frame_count,
        })
    return rows


def summarise(rows: list[dict]) -> dict:
    found, shown = sum(r["found"] for r in rows), sum(r["cracks_shown"] for r in rows)
    return {
        "recall": found / shown, "found": found, "shown": shown,
        "mean_error_mm": sum(r["mean_error_mm"] * r["found"] for r in rows) / max(found, 1),
        "extra_findings_per_flight": float(np.mean([r["extra_findings"] for r in rows])),
        "missed_within_gate_of_another_crack": sum(r["missed_within_gate_of_another_crack"] for r in rows),
        "seconds_per_frame": float(np.mean([r["seconds_per_frame"] for r in rows])),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[100, 101, 102])
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("results") / "localization.json")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for trajectory in ("line", "zigzag"):
            for seed in args.seeds:
                for r in run_flight(Path(tmp), trajectory=trajectory, seed=seed, frames=args.frames):
                    rows.append(r)
                    print(f"{r['variant']:17} {trajectory:6} seed {seed}: {r['found']}/{r['cracks_shown']} cracks "
                          f"within 150 mm, mean error {r['mean_error_mm']:.1f} mm, {r['extra_findings']} extra "
                          f"findings, {r['seconds_per_frame']:.2f} s/frame", flush=True)
    summary = {"date": date.today().isoformat(), "machine": machine_description(), "variants": {}}
    for variant in VARIANTS:
        s = summary["variants"][variant] = summarise([r for r in rows if r["variant"] == variant])
        print(f"{variant}: {s['found']}/{s['shown']} cracks within 150 mm ({s['recall']:.1%}), mean 3D error "
              f"{s['mean_error_mm']:.1f} mm, {s['extra_findings_per_flight']:.1f} extra findings per flight; "
              f"{s['missed_within_gate_of_another_crack']} of the {s['shown'] - s['found']} missed lie within "
              f"150 mm of another crack")
    summary["runs"] = rows
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(summary, indent=2) + "\n")


if __name__ == "__main__":
    main()
