"""Ingest throughput benchmark: 30 Hz 848x480 RGB-D sample flights ingested end to end, against their own length.

    nice -n 10 .venv/bin/python benchmarks/throughput.py [--quick] [--workers N] [--detector NAME] [--parts ...]

Three parts. Rate and quality: randomised sample flights (development seeds only, pipelines.sample.variation) at
30 frames/s are written as native recordings and ingested as `iiw ingest` does (server.flights.ingest, a fresh
SQLite database, each ingest in a child process) once per frame policy (every_frame and coverage); each ingest's
frames/s against the recording's 30, its wall time against the recording's length, and the recall and precision
of its reported findings (pipelines.geometry.evaluation.score_findings against the cracks wholly in view), so no
speed is bought with missed cracks. Memory: flights of 1k, 3k and 10k frames (distinct files looping over one
rendered set of poses) ingested with the coverage policy; peak memory is the largest sum of the resident memory
of the ingest and its worker processes, sampled every 0.2 s. Profile: cProfile of a serial ingest (workers=0):
the time of each stage (storing, the policy, the database rows, each part of a processed frame, fusion) and the
top functions by own time. Timings on a shared machine are upper bounds; each ingest also reports its CPU
seconds (its workers' included), which other work inflates less, and the load average. Writes
benchmarks/results/throughput.json and docs/images/throughput.png; with another --detector than the default,
throughput_NAME.json and throughput_NAME.png, so a learned detector's speed and quality on flights sit beside the
default's.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pstats
import shutil
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

import cv2
import numpy as np
import psutil
from machine import machine_description

from iiw.pipelines import registry
from iiw.pipelines.errors import UnknownPipelineError
from iiw.pipelines.flight import DEFAULT_DETECTOR

ROOT = Path(__file__).resolve().parents[1]
FRAME_RATE_HZ = 30.0
DEVELOPMENT_SEEDS = (1, 2, 3)  # never 9001+: those are held out
POLICIES = ("every_frame", "coverage")
PARTS = ("rate", "memory", "profile")
LENGTHS = (1000, 3000, 10000)
LOOPED_SET = 90  # distinct rendered poses a long flight loops over (3 s)
RSS_SAMPLE_S = 0.2


def write_flight(out: Path, *, seed: int, frames: int) -> tuple[Path, object]:
    """A randomised 30 Hz sample flight of `frames` frames as a native recording; (folder, SampleFlight)."""
    from iiw.pipelines.sample import Variation, generate_flight
    from iiw.pipelines.sample.options import RenderOptions

    flight = generate_flight(
        trajectory="line" if seed % 2 else "zigzag",
        seed=seed,
        frames=frames,
        options=RenderOptions(frame_rate_hz=FRAME_RATE_HZ),
        variation=Variation.draw(seed),
    )
    return flight.write(out), flight


def looped_flight(base: Path, out: Path, *, frames: int) -> Path:
    """A native recording of `frames` frames at 30 Hz whose images are copies (distinct files) of `base`'s, its
    poses looping over base's."""
    from iiw.pipelines.geometry.poses import quaternion_to_matrix
    from iiw.pipelines.recordings.writers import pose_line

    manifest = json.loads((base / "manifest.json").read_text())
    poses = [np.array([float(v) for v in line.split()[1:]]) for line in (base / "poses.txt").read_text().splitlines()]
    listed, lines = [], []
    (out / "colour").mkdir(parents=True)
    (out / "depth").mkdir()
    for index in range(frames):
        source = manifest["frames"][index % len(manifest["frames"])]
        stem = f"{index:06d}.png"
        shutil.copyfile(base / source["colour"], out / "colour" / stem)
        shutil.copyfile(base / source["depth"], out / "depth" / stem)
        timestamp = round(index / FRAME_RATE_HZ, 6)
        listed.append({"timestamp": timestamp, "colour": f"colour/{stem}", "depth": f"depth/{stem}"})
        values = poses[index % len(poses)]
        pose = np.eye(4)
        pose[:3, 3] = values[:3]
        pose[:3, :3] = quaternion_to_matrix(values[3:])
        lines.append(pose_line(timestamp, pose))
    manifest["frames"] = listed
    manifest["name"] = f"{manifest['name']}-looped-{frames}"
    (out / "manifest.json").write_text(json.dumps(manifest))
    (out / "poses.txt").write_text("".join(lines))
    return out


def ingest_child(recording: Path, work: Path, *, policy: str, workers: int | None, detector: str) -> dict:
    """Ingest `recording` with `detector` in a child process (this script with --child); its report, and the peak
    summed resident memory of it and its workers in MB."""
    out = work / "child.json"
    command = [sys.executable, __file__, "--child", str(recording), str(work), policy, str(workers), detector]
    child = subprocess.Popen(command, cwd=ROOT / "benchmarks")
    watched = psutil.Process(child.pid)
    peak = 0
    while child.poll() is None:
        try:
            tree = [watched, *watched.children(recursive=True)]
            peak = max(peak, sum(p.memory_info().rss for p in tree if p.is_running()))
        except psutil.Error:
            pass
        time.sleep(RSS_SAMPLE_S)
    if child.returncode != 0:
        raise SystemExit(f"ingest of {recording} ({policy}) failed with exit code {child.returncode}")
    report = json.loads(out.read_text())
    report["peak_rss_mb"] = peak / 2**20
    return report


def child_main(recording: Path, work: Path, policy: str, workers: str, detector: str) -> None:
    """Runs in the child: ingest into a fresh database in `work`, write child.json."""
    from iiw.pipelines.flight import PipelineChoice
    from iiw.pipelines.recordings import open_recording
    from iiw.server.db import make_engine, session_factory, upgrade
    from iiw.server.findings.service import export_json
    from iiw.server.flights.ingest import ingest_recording
    from iiw.server.flights.service import get_flight

    url = f"sqlite:///{work / 'iiw.db'}"
    upgrade(url)
    factory = session_factory(make_engine(url))
    opened = open_recording(recording)
    cpu_before = os.times()
    started = time.perf_counter()
    flight_id = ingest_recording(
        factory,
        recording=opened,
        data_dir=work / "data",
        choice=PipelineChoice(detector=detector, frame_policy={"mode": policy}),
        workers=None if workers == "None" else int(workers),
    )
    seconds = time.perf_counter() - started
    cpu_after = os.times()  # the workers have been joined: their CPU time is in children_*
    cpu_s = sum(
        getattr(cpu_after, part) - getattr(cpu_before, part)
        for part in ("user", "system", "children_user", "children_system")
    )
    with factory() as session:
        flight = get_flight(session, flight_id)
        processed = len(flight.runs[0].pipeline["frame_policy"].get("processed_frames", []))
        findings = export_json(session, flight=flight)["findings"]
    report = {
        "frames": opened.frame_count,
        "processed_frames": processed,
        "ingest_s": seconds,
        "ingest_cpu_s": cpu_s,
        "load_average_1min": os.getloadavg()[0],
        "findings": [{"kind": f["kind"], "position": f["position"], "length_mm": f.get("length_mm")} for f in findings],
    }
    (work / "child.json").write_text(json.dumps(report))


def score(report: dict, flight) -> dict:
    from iiw.pipelines.geometry.evaluation import score_findings, visible_defects

    truth = flight.ground_truth
    poses = flight.true_body_poses or flight.body_poses
    cracks = [d for d in truth["defects"] if d["kind"] == "crack"]
    shown = visible_defects(
        cracks, camera=flight.camera, camera_to_world=[p @ flight.camera.camera_to_body for p in poses]
    )
    found = [f for f in report["findings"] if f["kind"] == "crack"]
    scored = score_findings(
        [f["position"] for f in found], [f["length_mm"] for f in found], ground_truth=truth, shown=shown
    )
    matched = len(scored.matched)
    counted = matched + scored.duplicates + scored.false_findings
    return {
        "cracks_shown": scored.cracks_shown,
        "found": matched,
        "duplicates": scored.duplicates,
        "false_findings": scored.false_findings,
        "recall": matched / scored.cracks_shown if scored.cracks_shown else float("nan"),
        "precision": matched / counted if counted else float("nan"),
    }


def rate_and_quality(
    work: Path, *, seeds: tuple[int, ...], frames: int, workers: int | None, detector: str, policies: tuple[str, ...]
) -> list[dict]:
    rows = []
    for seed in seeds:
        folder, flight = write_flight(work / f"flight-{seed}", seed=seed, frames=frames)
        for policy in policies:
            run_dir = work / f"run-{seed}-{policy}"
            run_dir.mkdir()
            report = ingest_child(folder, run_dir, policy=policy, workers=workers, detector=detector)
            recorded_s = frames / FRAME_RATE_HZ
            row = {
                "seed": seed,
                "policy": policy,
                "frames": frames,
                "recorded_s": recorded_s,
                "ingest_s": report["ingest_s"],
                "ingest_cpu_s": report["ingest_cpu_s"],
                "load_average_1min": report["load_average_1min"],
                "frames_per_s": frames / report["ingest_s"],
                "times_real_time": recorded_s / report["ingest_s"],
                "processed_frames": report["processed_frames"],
                "peak_rss_mb": report["peak_rss_mb"],
                **score(report, flight),
            }
            rows.append(row)
            print(
                f"seed {seed} {policy:11s}: {row['frames_per_s']:.1f} frames/s ({row['times_real_time']:.2f}x real "
                f"time), {row['processed_frames']}/{frames} processed, recall {row['recall']:.2f}, precision "
                f"{row['precision']:.2f}, peak {row['peak_rss_mb']:.0f} MB, {row['ingest_cpu_s']:.0f} CPU s, load "
                f"{row['load_average_1min']:.1f}",
                flush=True,
            )
            shutil.rmtree(run_dir)
        shutil.rmtree(folder)
    return rows


def memory(work: Path, *, lengths: tuple[int, ...], workers: int | None, detector: str) -> list[dict]:
    base, _ = write_flight(work / "looped-base", seed=DEVELOPMENT_SEEDS[0], frames=LOOPED_SET)
    rows = []
    for frames in lengths:
        folder = looped_flight(base, work / f"looped-{frames}", frames=frames)
        run_dir = work / f"memory-{frames}"
        run_dir.mkdir()
        report = ingest_child(folder, run_dir, policy="coverage", workers=workers, detector=detector)
        rows.append(
            {
                "frames": frames,
                "ingest_s": report["ingest_s"],
                "ingest_cpu_s": report["ingest_cpu_s"],
                "load_average_1min": report["load_average_1min"],
                "frames_per_s": frames / report["ingest_s"],
                "processed_frames": report["processed_frames"],
                "peak_rss_mb": report["peak_rss_mb"],
            }
        )
        print(
            f"{frames} frames: {rows[-1]['frames_per_s']:.1f} frames/s, peak {report['peak_rss_mb']:.0f} MB", flush=True
        )
        shutil.rmtree(run_dir)
        shutil.rmtree(folder)
    return rows


# The ingest's stages as the profile names them: (stage, where the function is, its name). Their cumulative
# times overlap where one stage calls another (a processed frame's detection and localization are inside its
# processing), so the split is read per line, not summed.
PROFILED_STAGES = (
    ("store a frame: decode the recording's images, write the stored ones", "frame_workers.py", "_store_source"),
    ("  decode the recording's colour and depth", "recordings/types.py", "decode"),
    ("  encode and write the stored images", "flights/stored.py", "write_frame"),
    ("frame policy: decide every frame", "frame_policy.py", "decide"),
    ("database rows (frames, detections, findings)", "runs/writer.py", "add_frame"),
    ("  detection rows", "runs/writer.py", "add_result"),
    ("  findings and rivets", "runs/writer.py", "finish"),
    ("process a picked frame (all of it)", "frame_workers.py", "_process"),
    ("  decode the stored images", "flights/stored.py", "decoded"),
    ("  filters and detector", "pipelines/registry.py", "run"),
    ("  localization (per detection)", "pipelines/processing.py", "locate"),
    ("    line-end refinement", "geometry/line_ends.py", "refine_ends"),
    ("    plane fit of the surface depth", "geometry/backproject.py", "_surface_depth"),
    ("    centre line and sizing", "geometry/sizing.py", "centre_line_px"),
    ("  structure voxels", "geometry/structure.py", "frame_voxels"),
    ("  surface fit (domain check)", "pipelines/domain.py", "surface_fit"),
    ("fusion: each processed frame's observations joined to the findings", "fusion/multiview.py", "join"),
    ("fusion at the flight's end: drifted findings merged, evidence, rivets", "pipelines/flight.py", "finish"),
    ("  drifted findings merged", "fusion/multiview.py", "merge_drifted"),
    ("  evidence and calibrated confidence", "evidence/assess.py", "assess_findings"),
    ("3D structure: merge and save", "geometry/structure.py", "merge"),
)


def profile(work: Path, *, frames: int, detector: str, top: int = 10) -> dict:
    """cProfile of a serial coverage ingest of a 30 Hz flight: the time of each of PROFILED_STAGES (cumulative, s,
    and per call) and the `top` functions by own time."""
    folder, _ = write_flight(work / "profiled", seed=DEVELOPMENT_SEEDS[0], frames=frames)
    run_dir = work / "profile-run"
    run_dir.mkdir()
    profiler = cProfile.Profile()
    profiler.enable()
    child_main(folder, run_dir, "coverage", "0", detector)
    profiler.disable()
    processed = json.loads((run_dir / "child.json").read_text())["processed_frames"]
    stats = pstats.Stats(profiler, stream=io.StringIO())
    total = stats.total_tt  # type: ignore[attr-defined]
    entries = stats.stats.items()  # type: ignore[attr-defined]
    stages = []
    for stage, where, name in PROFILED_STAGES:
        matching = [
            (calls, cumulative)
            for (f, _, n), (_, calls, _, cumulative, _) in entries
            if n == name and f.endswith(where)
        ]
        calls = sum(c for c, _ in matching)
        cumulative = sum(t for _, t in matching)
        stages.append(
            {
                "stage": stage,
                "calls": calls,
                "cumulative_s": cumulative,
                "per_call_ms": 1000.0 * cumulative / calls if calls else None,
                "share_of_total": cumulative / total if total else float("nan"),
            }
        )
    hot = []
    for (filename, line, name), (_, calls, own, cumulative, _) in sorted(entries, key=lambda item: -item[1][2])[:top]:
        where = os.path.relpath(filename, ROOT) if filename.startswith(str(ROOT)) else Path(filename).name
        hot.append(
            {
                "function": f"{where}:{line}({name})",
                "calls": calls,
                "own_s": own,
                "cumulative_s": cumulative,
                "share_of_total": own / total if total else float("nan"),
            }
        )
    return {"frames": frames, "processed_frames": processed, "total_s": total, "stages": stages, "top_by_own_time": hot}


def plot(rate: list[dict], lengths: list[dict], path: Path) -> None:
    """Frames/s per policy against the recording's 30 (left); peak memory against flight length (right)."""
    width, height, pad = 1000, 400, 60
    image = np.full((height, width, 3), 255, np.uint8)
    black, font = (0, 0, 0), cv2.FONT_HERSHEY_SIMPLEX
    colours = {"every_frame": (60, 60, 200), "coverage": (40, 150, 40)}
    # Left: bars of frames/s per flight and policy, with the 30 frames/s line.
    left_w = width // 2 - pad
    top = 2 * pad
    plot_h = height - top - pad
    most = max([r["frames_per_s"] for r in rate] + [FRAME_RATE_HZ]) * 1.15
    cv2.putText(image, "ingest frames/s (line: 30 Hz recording)", (pad, pad), font, 0.5, black, 1)
    bar = max(4, left_w // max(1, 2 * len(rate)))
    for k, row in enumerate(rate):
        x = pad + k * 2 * bar
        h = int(plot_h * row["frames_per_s"] / most)
        cv2.rectangle(image, (x, top + plot_h - h), (x + bar, top + plot_h), colours[row["policy"]], -1)
    y30 = top + plot_h - int(plot_h * FRAME_RATE_HZ / most)
    cv2.line(image, (pad, y30), (pad + left_w, y30), black, 1)
    for n, (policy, colour) in enumerate(colours.items()):
        cv2.putText(image, policy, (pad + 150 * n, height - 20), font, 0.5, colour, 1)
    # Right: peak memory (MB) against frames.
    x0 = width // 2 + pad
    right_w = width - x0 - pad
    cv2.putText(image, "peak memory (MB) vs flight length (frames)", (x0, pad), font, 0.5, black, 1)
    if lengths:
        most_mb = max(r["peak_rss_mb"] for r in lengths) * 1.2
        most_frames = max(r["frames"] for r in lengths)
        points = [
            (x0 + int(right_w * r["frames"] / most_frames), top + plot_h - int(plot_h * r["peak_rss_mb"] / most_mb))
            for r in lengths
        ]
        for (x, y), row in zip(points, lengths, strict=True):
            cv2.circle(image, (x, y), 5, colours["coverage"], -1)
            cv2.putText(image, f"{row['frames']}: {row['peak_rss_mb']:.0f}", (x - 60, y - 10), font, 0.45, black, 1)
        cv2.polylines(image, [np.array(points, np.int32)], False, colours["coverage"], 2)
    cv2.line(image, (x0, top + plot_h), (x0 + right_w, top + plot_h), black, 1)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), image)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="smoke run: one 4 s flight, flights of 300 and 1k frames")
    parser.add_argument("--workers", type=int, help="ingest worker processes (default: ingest's own choice)")
    parser.add_argument(
        "--detector", default=DEFAULT_DETECTOR, help=f"the detector every ingest runs ({DEFAULT_DETECTOR})"
    )
    parser.add_argument(
        "--policies", nargs="+", choices=POLICIES, default=list(POLICIES), help="frame policies of the rate part"
    )
    parser.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS), help="which parts run (all)")
    parser.add_argument("--output", type=Path, help="results file (default: benchmarks/results/throughput[_NAME].json)")
    parser.add_argument("--plot", type=Path, help="plot (default: docs/images/throughput[_NAME].png)")
    args = parser.parse_args()
    try:
        registry.get("detector", args.detector)
    except UnknownPipelineError as error:
        parser.error(f"--detector: {error}")
    name = "throughput" if args.detector == DEFAULT_DETECTOR else f"throughput_{args.detector}"
    output = args.output or ROOT / "benchmarks" / "results" / f"{name}.json"
    plot_path = args.plot or ROOT / "docs" / "images" / f"{name}.png"
    policies = tuple(p for p in POLICIES if p in args.policies)
    seeds = DEVELOPMENT_SEEDS[:1] if args.quick else DEVELOPMENT_SEEDS
    frames = 120 if args.quick else 900
    lengths = (300, 1000) if args.quick else LENGTHS
    started = time.perf_counter()
    rate, by_length, hot = [], [], None
    with tempfile.TemporaryDirectory(prefix="iiw-throughput-") as temporary:
        work = Path(temporary)
        if "rate" in args.parts:
            rate = rate_and_quality(
                work, seeds=seeds, frames=frames, workers=args.workers, detector=args.detector, policies=policies
            )
        if "memory" in args.parts:
            by_length = memory(work, lengths=lengths, workers=args.workers, detector=args.detector)
        if "profile" in args.parts:
            hot = profile(work, frames=40 if args.quick else 150, detector=args.detector)
    summary = {}
    for policy in policies if rate else ():
        group = [r for r in rate if r["policy"] == policy]
        shown = sum(r["cracks_shown"] for r in group)
        found = sum(r["found"] for r in group)
        counted = found + sum(r["duplicates"] + r["false_findings"] for r in group)
        summary[policy] = {
            "flights": len(group),
            "frames_per_s": float(np.mean([r["frames_per_s"] for r in group])),
            "times_real_time": float(np.mean([r["times_real_time"] for r in group])),
            "processed_share": float(np.mean([r["processed_frames"] / r["frames"] for r in group])),
            "recall": found / shown if shown else float("nan"),
            "precision": found / counted if counted else float("nan"),
            "peak_rss_mb": float(max(r["peak_rss_mb"] for r in group)),
        }
    result = {
        "benchmark": "throughput",
        "date": date.today().isoformat(),
        "machine": machine_description(),
        "quick": args.quick,
        "detector": args.detector,
        "recording": {"frame_rate_hz": FRAME_RATE_HZ, "size": "848x480 RGB-D", "seeds": list(seeds)},
        "summary": summary,
    }
    if {"coverage", "every_frame"} <= set(summary):
        coverage, every = summary["coverage"], summary["every_frame"]
        result["coverage_against_every_frame"] = {
            "recall_difference": coverage["recall"] - every["recall"],
            "precision_difference": coverage["precision"] - every["precision"],
            "keeps_up_with_the_camera": coverage["times_real_time"] >= 1.0,
        }
    result |= {"flights": rate, "memory_by_length": by_length}
    if hot is not None:
        result["profile"] = hot
    result |= {
        "seconds": time.perf_counter() - started,
        "note": "on a machine shared with other work the timings are upper bounds",
    }
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(json.dumps(result, indent=2) + "\n")
    plot(rate, by_length, plot_path)
    for policy, s in summary.items():
        print(
            f"{policy}: {s['frames_per_s']:.1f} frames/s ({s['times_real_time']:.2f}x real time), recall "
            f"{s['recall']:.2f}, precision {s['precision']:.2f}, peak {s['peak_rss_mb']:.0f} MB"
        )
    if hot is not None:
        print(f"profile of a serial coverage ingest ({hot['processed_frames']} of {hot['frames']} frames processed):")
        for stage in hot["stages"]:
            print(f"  {stage['stage']:70s} {stage['cumulative_s']:7.1f} s in {stage['calls']} calls")
    print(f"wrote {output} in {result['seconds']:.0f} s")


if __name__ == "__main__":
    if len(sys.argv) == 7 and sys.argv[1] == "--child":
        child_main(Path(sys.argv[2]), Path(sys.argv[3]), sys.argv[4], sys.argv[5], sys.argv[6])
    else:
        main()
