"""Findings quality benchmark: randomised sample flights ingested end to end, findings scored against ground truth.

    nice -n 10 .venv/bin/python benchmarks/findings_quality.py [--frames 30] [--dense-frames 96] [--quick] [--workers 2]

Each flight is drawn from its seed (pipelines.sample.variation: lighting, paint, dirt, glare, seams and lap
joints with steps, bright-edged scratches, rivet patterns, the panel's edge with a hangar wall behind it, motion
blur, depth bias, correlated depth noise, dropouts and pose error), written as a native recording and ingested
the way `iiw ingest` does it (server.flights.ingest.ingest_recording, default pipeline, a temporary SQLite
database); its reported findings (what `iiw findings` exports) are scored with
pipelines.geometry.evaluation.score_findings against every crack wholly in view in some frame: precision
(matches over matches, duplicates and false findings), recall, duplicates, missed cracks by why (merged into
another finding, a finding below the reporting threshold, never detected), false findings by what they lie on
(seam, scratch, paint chip, rivet, panel edge, background beyond the edge, nothing), mean 3D error, and lengths within 15 % for matched
cracks over 20 mm; per standoff (0.5, 1, 1.5, 2 m). A long, dense case beside them: the first seeds of each set flown
at 1 m with many more frames over the same path at 30 Hz (--dense-frames), since a flight of more frames must not
make its false findings look stronger; it is summarised apart ("dense"). Every finding on the real TUM RGB-D recordings
(tum_rgbd_fr1_desk_subset, tum_rgbd_fr3_cabinet_keyframes: no cracks) is a false alarm; their count is reported.

Two seed sets are kept apart. DEVELOPMENT seeds may be looked at while tuning the pipeline. HELD-OUT seeds must
not be: no parameter, threshold or model may be chosen by looking at their flights or figures; they only
measure. Writes benchmarks/results/findings_quality.json and docs/images/findings-quality.png.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from datetime import date
from pathlib import Path

import cv2
import numpy as np
from machine import machine_description
from sqlalchemy.orm import sessionmaker

from iiw.pipelines.geometry.evaluation import (
    FALSE_FINDING_CAUSES,
    MISS_CAUSES,
    missed_causes,
    score_findings,
    visible_defects,
)
from iiw.pipelines.recordings import open_recording
from iiw.pipelines.sample import Variation, generate_flight
from iiw.pipelines.sample.options import DEFAULT_FRAME_RATE_HZ, RenderOptions
from iiw.server.db import make_engine, session_factory, upgrade
from iiw.server.findings.service import export_json
from iiw.server.flights.ingest import ingest_recording
from iiw.server.flights.service import get_flight

DEVELOPMENT_SEEDS = tuple(range(1, 13))
HELD_OUT_SEEDS = tuple(range(9001, 9011))
SETS = {"development": DEVELOPMENT_SEEDS, "held-out": HELD_OUT_SEEDS}
STANDOFFS_M = (0.5, 1.0, 1.5, 2.0)
# The long, dense case: its standoff and frame clock (a 30 Hz camera; the frames stay spread over the same path).
DENSE_STANDOFF_M = 1.0
DENSE_FRAME_RATE_HZ = 30.0
TUM_RECORDINGS = ("tum_rgbd_fr1_desk_subset", "tum_rgbd_fr3_cabinet_keyframes")
LENGTH_TOLERANCE = 0.15
ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = ROOT.parent / "shared" / "data"


def ingest_findings(
    factory, data_dir: Path, recording_path: Path, **open_options
) -> tuple[list[dict], list[dict], float]:
    """Ingest a recording as `iiw ingest` does; its reported findings (what `iiw findings` exports), the weak ones
    that `iiw findings --all` adds, and the ingest's seconds per frame."""
    recording = open_recording(recording_path, **open_options)
    started = time.perf_counter()
    flight_id = ingest_recording(factory, recording=recording, data_dir=data_dir)
    seconds = time.perf_counter() - started
    with factory() as session:
        flight = get_flight(session, flight_id)
        reported = export_json(session, flight=flight)["findings"]
        listed = {f["id"] for f in reported}
        weak = [f for f in export_json(session, flight=flight, include_weak=True)["findings"] if f["id"] not in listed]
    return reported, weak, seconds / recording.frame_count


def run_flight(
    factory, work: Path, *, seed: int, seed_set: str, case: str, standoff_m: float, frames: int, frame_rate_hz: float
) -> dict:
    trajectory = "line" if seed % 2 else "zigzag"
    flight = generate_flight(
        trajectory=trajectory,
        seed=seed,
        frames=frames,
        options=RenderOptions(standoff_m=standoff_m, frame_rate_hz=frame_rate_hz),
        variation=Variation.draw(seed),
    )
    folder = flight.write(work / flight.name)
    findings, weak_findings, seconds_per_frame = ingest_findings(factory, work / "data", folder)
    truth = flight.ground_truth
    true_poses = flight.true_body_poses or flight.body_poses
    cracks = [d for d in truth["defects"] if d["kind"] == "crack"]
    shown = visible_defects(
        cracks, camera=flight.camera, camera_to_world=[p @ flight.camera.camera_to_body for p in true_poses]
    )
    cracks_found = [f for f in findings if f["kind"] == "crack"]
    score = score_findings(
        [f["position"] for f in cracks_found],
        [f.get("length_mm") for f in cracks_found],
        ground_truth=truth,
        shown=shown,
    )
    missed = missed_causes(
        shown,
        matched=[j for _, j in score.matched],
        reported=[f["position"] for f in cracks_found],
        weak=[f["position"] for f in weak_findings if f["kind"] == "crack"],
    )
    return {
        "set": seed_set,
        "case": case,
        "seed": seed,
        "trajectory": trajectory,
        "standoff_m": standoff_m,
        "frames": flight.frame_count,
        "frame_rate_hz": frame_rate_hz,
        "edge": truth["variation"].get("edge"),
        "findings": len(findings),
        "other_kinds": len(findings) - len(cracks_found),
        "cracks_shown": score.cracks_shown,
        "found": len(score.matched),
        "duplicates": score.duplicates,
        "partly_seen_cracks_found": score.partial,
        "false_findings": score.false_findings,
        "false_by_cause": score.false_by_cause,
        "missed_by_cause": {c: sum(1 for m in missed.values() if m == c) for c in MISS_CAUSES},
        "never_detected_lengths_mm": [shown[j]["length_mm"] for j, m in missed.items() if m == "never detected"],
        "errors_mm": [float(e) * 1000 for e in score.errors_m],
        "length_errors": list(score.length_errors),
        "ingest_seconds_per_frame": seconds_per_frame,
    }


@contextmanager
def temporary_database() -> Iterator[tuple[sessionmaker, Path]]:
    """A session factory on a fresh SQLite database in a temporary folder, and that folder."""
    with tempfile.TemporaryDirectory(prefix="iiw-findings-quality-") as temporary:
        work = Path(temporary)
        database_url = f"sqlite:///{work / 'iiw.db'}"
        upgrade(database_url)
        yield session_factory(make_engine(database_url)), work


def run_flights(jobs: list[dict]) -> list[dict]:
    """run_flight for each job (its keyword arguments), on a database of their own (one worker's share)."""
    rows = []
    with temporary_database() as (factory, work):
        for job in jobs:
            row = run_flight(factory, work, **job)
            rows.append(row)
            print(
                f"{row['set']:11s} seed {row['seed']:5d} {row['trajectory']:6s} {row['standoff_m']:g} m "
                f"{row['frames']} frames: "
                f"{row['found']}/{row['cracks_shown']} found, {row['duplicates']} duplicates, "
                f"{row['false_findings']} false {row['false_by_cause']}",
                flush=True,
            )
    return rows


def summarise(rows: list[dict]) -> dict:
    """Figures pooled over a group of flights."""
    found = sum(r["found"] for r in rows)
    shown = sum(r["cracks_shown"] for r in rows)
    duplicates = sum(r["duplicates"] for r in rows)
    false = sum(r["false_findings"] for r in rows)
    errors = [e for r in rows for e in r["errors_mm"]]
    lengths = np.abs([e for r in rows for e in r["length_errors"]])
    never_detected = [length for r in rows for length in r["never_detected_lengths_mm"]]
    scored = found + duplicates + false
    return {
        "flights": len(rows),
        "cracks_shown": shown,
        "found": found,
        "duplicates": duplicates,
        "false_findings": false,
        "false_by_cause": {c: sum(r["false_by_cause"][c] for r in rows) for c in FALSE_FINDING_CAUSES},
        "precision": found / scored if scored else float("nan"),
        "recall": found / shown if shown else float("nan"),
        "missed_by_cause": {c: sum(r["missed_by_cause"][c] for r in rows) for c in MISS_CAUSES},
        "never_detected_median_length_mm": float(np.median(never_detected)) if never_detected else float("nan"),
        "false_findings_per_flight": false / len(rows) if rows else float("nan"),
        "false_findings_per_true_crack_found": false / found if found else float("nan"),
        "mean_error_mm": float(np.mean(errors)) if errors else float("nan"),
        "lengths_measured": int(lengths.size),
        "lengths_within_15_percent": float(np.mean(lengths <= LENGTH_TOLERANCE)) if lengths.size else float("nan"),
    }


def plot(summary: dict, path: Path) -> None:
    """Precision and recall against standoff per seed set (left); false findings per flight by cause (middle); the
    share of cracks in view left unreported at each standoff, by why (right)."""
    width, height = 1480, 420
    image = np.full((height, width, 3), 255, np.uint8)
    black, grey = (0, 0, 0), (205, 205, 205)
    font = cv2.FONT_HERSHEY_SIMPLEX
    left, top, right, bottom = 70, 50, 470, 360

    def xy(standoff: float, value: float) -> tuple[int, int]:
        x = left + (standoff - 0.3) / (2.2 - 0.3) * (right - left)
        return int(round(x)), int(round(bottom - value * (bottom - top)))

    for value in np.linspace(0, 1, 6):
        _, y = xy(0.3, value)
        cv2.line(image, (left, y), (right, y), grey, 1)
        cv2.putText(image, f"{value:.1f}", (left - 40, y + 5), font, 0.45, black, 1, cv2.LINE_AA)
    for standoff in STANDOFFS_M:
        x, _ = xy(standoff, 0)
        cv2.putText(image, f"{standoff:g} m", (x - 18, bottom + 22), font, 0.45, black, 1, cv2.LINE_AA)
    cv2.rectangle(image, (left, top), (right, bottom), black, 1)
    cv2.putText(image, "precision (solid), recall (dashed) vs standoff", (left, top - 18), font, 0.5, black, 1)
    colours = {"development": (200, 120, 0), "held-out": (40, 40, 220)}  # BGR: blue, red
    for seed_set, colour in colours.items():
        for metric, dashed in (("precision", False), ("recall", True)):
            points = [
                xy(s, summary[seed_set]["by_standoff"][f"{s:g}"][metric])
                for s in STANDOFFS_M
                if np.isfinite(summary[seed_set]["by_standoff"][f"{s:g}"][metric])
            ]
            for a, b in zip(points[:-1], points[1:], strict=False):
                if dashed:
                    for t in np.linspace(0, 1, 9)[::2]:
                        start = (np.array(a) + (np.array(b) - a) * t).astype(int)
                        end = (np.array(a) + (np.array(b) - a) * min(t + 0.11, 1)).astype(int)
                        cv2.line(image, tuple(int(v) for v in start), tuple(int(v) for v in end), colour, 2)
                else:
                    cv2.line(image, a, b, colour, 2, cv2.LINE_AA)
            for p in points:
                cv2.circle(image, p, 4, colour, -1, cv2.LINE_AA)
    for k, (seed_set, colour) in enumerate(colours.items()):
        cv2.putText(image, seed_set, (left + 10 + 150 * k, bottom + 45), font, 0.5, colour, 1, cv2.LINE_AA)
    # Right: stacked bars of false findings per flight by cause.
    bar_left, bar_right = 560, 900
    causes = FALSE_FINDING_CAUSES
    shades = [(60, 60, 60), (0, 160, 230), (180, 105, 255), (0, 140, 0), (200, 60, 160), (0, 200, 255), (170, 170, 170)]
    peak = max(max(summary[s]["all"]["false_findings_per_flight"], 0.1) for s in colours)
    scale = (bottom - top) / (peak * 1.15)
    cv2.putText(image, "false findings per flight, by what they lie on", (bar_left - 20, top - 18), font, 0.5, black, 1)
    for k, seed_set in enumerate(colours):
        x0 = bar_left + 30 + k * 130
        y = bottom
        flights = summary[seed_set]["all"]["flights"] or 1
        for cause, shade in zip(causes, shades, strict=True):
            h = summary[seed_set]["all"]["false_by_cause"][cause] / flights * scale
            cv2.rectangle(image, (x0, int(y - h)), (x0 + 80, int(y)), shade, -1)
            y -= h
        cv2.putText(image, seed_set, (x0, bottom + 22), font, 0.45, black, 1, cv2.LINE_AA)
        value = summary[seed_set]["all"]["false_findings_per_flight"]
        cv2.putText(image, f"{value:.1f}", (x0 + 20, int(y) - 6), font, 0.45, black, 1, cv2.LINE_AA)
    for k, (cause, shade) in enumerate(zip(causes, shades, strict=True)):
        cv2.rectangle(image, (bar_right - 10, top + 10 + 20 * k), (bar_right + 2, top + 22 + 20 * k), shade, -1)
        cv2.putText(image, cause, (bar_right + 8, top + 21 + 20 * k), font, 0.42, black, 1, cv2.LINE_AA)
    _plot_misses(image, summary, colours, left=1100, right=1440, top=top, bottom=bottom)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), image)


def _plot_misses(
    image: np.ndarray, summary: dict, colours: dict, *, left: int, right: int, top: int, bottom: int
) -> None:
    """Stacked bars, a pair (development, held-out) a standoff: missed cracks over cracks in view, by MISS_CAUSES."""
    black = (0, 0, 0)
    font = cv2.FONT_HERSHEY_SIMPLEX
    shades = {"merged": (0, 140, 255), "weak evidence": (0, 210, 240), "never detected": (90, 90, 90)}
    scale = (bottom - top) / 0.6  # a bar the panel's height is 60 % of the cracks missed
    cv2.putText(image, "cracks missed, share of those in view", (left - 40, top - 18), font, 0.5, black, 1)
    for share in (0.2, 0.4, 0.6):
        y = int(bottom - share * scale)
        cv2.line(image, (left - 5, y), (right, y), (205, 205, 205), 1)
        cv2.putText(image, f"{share:.1f}", (left - 35, y + 5), font, 0.45, black, 1, cv2.LINE_AA)
    cv2.line(image, (left - 5, bottom), (right, bottom), black, 1)
    step = (right - left) / len(STANDOFFS_M)
    for k, standoff in enumerate(STANDOFFS_M):
        for j, seed_set in enumerate(colours):
            group = summary[seed_set]["by_standoff"][f"{standoff:g}"]
            x0 = int(left + k * step + j * 30)
            y = float(bottom)
            for cause in MISS_CAUSES:
                h = group["missed_by_cause"][cause] / max(group["cracks_shown"], 1) * scale
                cv2.rectangle(image, (x0, int(y - h)), (x0 + 26, int(y)), shades[cause], -1)
                y -= h
            cv2.rectangle(image, (x0, int(y)), (x0 + 26, bottom), colours[seed_set], 1)
        cv2.putText(image, f"{standoff:g} m", (int(left + k * step) + 8, bottom + 22), font, 0.45, black, 1)
    for k, cause in enumerate(MISS_CAUSES):
        cv2.rectangle(image, (left + 10, top + 8 + 20 * k), (left + 22, top + 20 + 20 * k), shades[cause], -1)
        cv2.putText(image, cause, (left + 28, top + 19 + 20 * k), font, 0.42, black, 1, cv2.LINE_AA)
    cv2.putText(image, "outline: set (blue dev, red held-out)", (left, bottom + 45), font, 0.42, black, 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=24, help="frames per flight (default 24)")
    parser.add_argument(
        "--seeds-per-set", type=int, default=4, help="the first N seeds of each set, each flown at every standoff"
    )
    parser.add_argument(
        "--dense-frames", type=int, default=96, help="frames of each dense flight (30 Hz, 1 m; default 96)"
    )
    parser.add_argument(
        "--dense-seeds-per-set", type=int, default=2, help="the first N seeds of each set also flown dense"
    )
    parser.add_argument(
        "--quick", action="store_true", help="smoke run: one seed of each set at 1 m, 8 frames (dense: 16)"
    )
    parser.add_argument("--workers", type=int, default=1, help="processes flying the flights side by side")
    parser.add_argument("--output", type=Path, default=ROOT / "benchmarks" / "results" / "findings_quality.json")
    parser.add_argument("--plot", type=Path, default=ROOT / "docs" / "images" / "findings-quality.png")
    args = parser.parse_args()
    sets = {name: seeds[: 1 if args.quick else args.seeds_per_set] for name, seeds in SETS.items()}
    standoffs = (1.0,) if args.quick else STANDOFFS_M
    frames = 8 if args.quick else args.frames
    dense_frames = 16 if args.quick else args.dense_frames
    dense_sets = {name: seeds[: 1 if args.quick else args.dense_seeds_per_set] for name, seeds in SETS.items()}
    started = time.perf_counter()
    # The dense flights first: the longest jobs, spread over the workers before the short ones fill in.
    dense = [(seed_set, seed, "dense", DENSE_STANDOFF_M) for seed_set, seeds in dense_sets.items() for seed in seeds]
    standard = [
        (seed_set, seed, "standard", m) for seed_set, seeds in sets.items() for seed in seeds for m in standoffs
    ]
    jobs = [
        {
            "seed": seed,
            "seed_set": seed_set,
            "case": case,
            "standoff_m": standoff_m,
            "frames": dense_frames if case == "dense" else frames,
            "frame_rate_hz": DENSE_FRAME_RATE_HZ if case == "dense" else DEFAULT_FRAME_RATE_HZ,
        }
        for seed_set, seed, case, standoff_m in dense + standard
    ]
    shares = [jobs[k :: args.workers] for k in range(args.workers)]
    tum = {}
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        measured = [pool.submit(run_flights, share) for share in shares]
        with temporary_database() as (factory, work):
            for name in TUM_RECORDINGS[:1] if args.quick else TUM_RECORDINGS:
                folder = SHARED_DATA / name
                if not folder.is_dir():
                    continue
                findings, _, seconds = ingest_findings(factory, work / "data", folder, format="tum")
                tum[name] = {"findings": len(findings), "ingest_seconds_per_frame": seconds}
                print(f"{name}: {len(findings)} findings (every one a false alarm)", flush=True)
        # Back in the order of the jobs, whichever worker flew them.
        rows = [row for k in range(len(jobs)) for row in [measured[k % args.workers].result()[k // args.workers]]]
    summary = {}
    for seed_set in sets:
        group = [r for r in rows if r["set"] == seed_set and r["case"] == "standard"]
        summary[seed_set] = {
            "all": summarise(group),
            "by_standoff": {f"{s:g}": summarise([r for r in group if r["standoff_m"] == s]) for s in standoffs},
            "dense": summarise([r for r in rows if r["set"] == seed_set and r["case"] == "dense"]),
        }
    result = {
        "benchmark": "findings_quality",
        "date": date.today().isoformat(),
        "machine": machine_description(),
        "quick": args.quick,
        "frames_per_flight": frames,
        "dense_flights": {
            "frames": dense_frames,
            "frame_rate_hz": DENSE_FRAME_RATE_HZ,
            "standoff_m": DENSE_STANDOFF_M,
            "seeds": {name: list(seeds) for name, seeds in dense_sets.items()},
        },
        "seed_sets": {
            "development": {"seeds": list(sets["development"]), "use": "may be looked at while tuning"},
            "held-out": {"seeds": list(sets["held-out"]), "use": "never looked at while tuning: measurement only"},
        },
        "scoring": {
            "gate_m": 0.15,
            "duplicate_or_cause_within_m": 0.02,
            "precision": "matched / (matched + duplicates + false findings); findings on cracks never wholly "
            "in view are left out",
            "length_tolerance": LENGTH_TOLERANCE,
            "min_measured_length_mm": 20.0,
        },
        "summary": summary,
        "tum_no_crack_recordings": tum,
        "flights": rows,
        "seconds": time.perf_counter() - started,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")
    if standoffs == STANDOFFS_M:
        plot(summary, args.plot)
    for seed_set in sets:
        s = summary[seed_set]["all"]
        print(
            f"{seed_set} seeds ({'tuning may look' if seed_set == 'development' else 'no tuning may look'}): "
            f"precision {s['precision']:.2f}, recall {s['recall']:.2f}, {s['duplicates']} duplicates, "
            f"{s['false_findings_per_flight']:.1f} false findings a flight {s['false_by_cause']}, "
            f"mean 3D error {s['mean_error_mm']:.1f} mm, lengths within 15 % {s['lengths_within_15_percent']:.2f}, "
            f"missed {s['missed_by_cause']}"
        )
        d = summary[seed_set]["dense"]
        print(
            f"  dense ({dense_frames} frames at {DENSE_FRAME_RATE_HZ:g} Hz, {DENSE_STANDOFF_M:g} m): precision "
            f"{d['precision']:.2f}, recall {d['recall']:.2f}, {d['duplicates']} duplicates, "
            f"{d['false_findings_per_flight']:.1f} false findings a flight {d['false_by_cause']}"
        )
    print(f"wrote {args.output} in {result['seconds']:.0f} s")


if __name__ == "__main__":
    main()
