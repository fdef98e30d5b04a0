"""Localization benchmark: the ACIS method and IIW's side by side on the same sample flights.

    nice -n 10 .venv/bin/python benchmarks/localization.py [--seeds 100 101 102 103 104] [--frames 30] [--quick]

Every flight is rendered once and run through the baseline detector once; each frame's detections are then
located and fused twice: ACIS as published (box centre at the median mask depth, Algorithm 1's 150 mm duplicate
rejection) and IIW (crack line on a robust surface plane, its ends found in the image, covariance-weighted
multi-view fusion with class, shape and same-frame tests). The flights cover both trajectories, standoffs of
0.5 to 2 m, depth noise of 0.5x to 4x a RealSense D455's, and stereo-only flights (depth from the rendered
stereo pair by pipelines.geometry.stereo).

Scored against every crack fully in view in at least one frame: one-to-one matching within 150 mm (the ACIS
gate), per-axis RMSE, mean 3D error, missed cracks, duplicates (extra findings on a true crack's line) and false
findings, and the length error of the matched cracks longer than 20 mm. Seeds 1-99 are the tuning seeds; the
README says which seeds from 100 up were looked at while a method was built. Writes
benchmarks/results/localization.json and docs/images/localization-error-vs-standoff.png.
"""

from __future__ import annotations

import argparse
import json
import time
from datetime import date
from functools import partial
from pathlib import Path

import cv2
import numpy as np
from machine import machine_description

from iiw.pipelines import registry
from iiw.pipelines.fusion.acis import fuse_observations
from iiw.pipelines.fusion.lines import median_distance_to_line
from iiw.pipelines.fusion.multiview import fuse_cracks
from iiw.pipelines.geometry.backproject import locate_crack, locate_detection
from iiw.pipelines.geometry.evaluation import score_localization, visible_defects
from iiw.pipelines.geometry.stereo import stereo_depth
from iiw.pipelines.sample import generate_flight
from iiw.pipelines.sample.noise import DEPTH_NOISE_PER_M2
from iiw.pipelines.sample.options import RenderOptions

GATE_M = 0.15
# An extra finding this close to a true crack's line is a duplicate of it; further away, a false finding.
DUPLICATE_DISTANCE_M = 0.02
MIN_MEASURED_LENGTH_MM = 20.0
METHODS = ("ACIS", "IIW")
STANDOFFS_M = (0.5, 1.0, 1.5, 2.0)
NOISE_MULTIPLES = (2.0, 4.0)
STEREO_BASELINE_M = 0.095
ROOT = Path(__file__).resolve().parents[1]


def run_flight(*, trajectory: str, seed: int, frames: int, options: RenderOptions) -> list[dict]:
    """Render, detect once, locate and fuse with both methods, score each."""
    flight = generate_flight(trajectory=trajectory, seed=seed, frames=frames, options=options)
    detector = registry.get("detector", "baseline")
    params = detector.validate({})
    camera = flight.camera
    located = {method: ([], []) for method in METHODS}
    poses, seconds = [], {"detect": 0.0, "ACIS": 0.0, "IIW": 0.0, "stereo": 0.0}
    for frame in flight.frames():
        poses.append(frame.camera_to_world(camera))
        started = time.perf_counter()
        detections = detector.run(frame.colour, params).detections
        seconds["detect"] += time.perf_counter() - started
        depth = frame.depth
        if depth is None:
            started = time.perf_counter()
            depth = stereo_depth(frame.colour, right=frame.right, camera=camera)
            seconds["stereo"] += time.perf_counter() - started
        for method, locate in (("ACIS", locate_detection), ("IIW", partial(locate_crack, image=frame.colour))):
            started = time.perf_counter()
            for detection in detections:
                observation = locate(detection, depth=depth, camera=camera, body_to_world=frame.body_to_world)
                if observation is not None:
                    located[method][0].append(observation)
                    located[method][1].append(frame.index)
            seconds[method] += time.perf_counter() - started
    cracks = [d for d in flight.ground_truth["defects"] if d["kind"] == "crack"]
    shown = visible_defects(cracks, camera=camera, camera_to_world=poses)
    rows = []
    for method in METHODS:
        observations, frame_of = located[method]
        started = time.perf_counter()
        if method == "ACIS":
            findings = fuse_observations(observations, gate_m=GATE_M)
        else:
            findings = fuse_cracks(observations, gate_m=GATE_M, frames=frame_of)
        fusion_s = time.perf_counter() - started
        crack_findings = [f for f in findings if f.kind == "crack"]
        rows.append(
            score(crack_findings, shown, cracks)
            | {
                "method": method,
                "trajectory": trajectory,
                "seed": seed,
                "frames": flight.frame_count,
                "standoff_m": options.standoff_m,
                "depth_noise_per_m2": options.depth_noise_per_m2,
                "depth": "stereo" if not options.depth else "rgbd",
                "seconds_per_frame": (seconds["detect"] + seconds["stereo"] + seconds[method] + fusion_s) / frames,
                "locate_seconds_per_frame": (seconds[method] + fusion_s) / frames,
            }
        )
    return rows


def score(findings, shown: list[dict], cracks: list[dict]) -> dict:
    result = score_localization([f.position for f in findings], [d["position"] for d in shown], gate_m=GATE_M)
    truth = np.array([d["position"] for d in shown]).reshape(-1, 3)
    matched_findings, length_errors, pairs = set(), [], []
    for j, defect in enumerate(shown):
        if not result.truth_matched[j]:
            continue
        # The finding the one-to-one matching gave this crack: the closest finding not yet taken.
        order = np.argsort([np.linalg.norm(np.asarray(f.position) - truth[j]) for f in findings])
        i = next(int(k) for k in order if int(k) not in matched_findings)
        matched_findings.add(i)
        pairs.append((defect["id"], i))
        if defect["length_mm"] > MIN_MEASURED_LENGTH_MM and findings[i].length_m is not None:
            length_errors.append((findings[i].length_m * 1000 - defect["length_mm"]) / defect["length_mm"])
    lines = [np.asarray(d["polyline"]) for d in cracks]
    shown_ids = {d["id"] for d in shown}
    duplicates = false_findings = partial = 0
    for i, finding in enumerate(findings):
        if i in matched_findings:
            continue
        distances = [median_distance_to_line(np.asarray(finding.position)[None], line) for line in lines]
        nearest = int(np.argmin(distances))
        if distances[nearest] > DUPLICATE_DISTANCE_M:
            false_findings += 1
        elif cracks[nearest]["id"] in shown_ids:
            duplicates += 1
        else:
            partial += 1  # a crack never wholly in view: found, but not scored
    errors = np.abs(length_errors) if length_errors else np.zeros(0)
    return {
        "cracks_shown": len(shown),
        "found": result.matched,
        "missed": len(shown) - result.matched,
        "mean_error_mm": result.mean_error_m * 1000,
        "rmse_xyz_mm": [float(v) * 1000 for v in result.rmse_xyz_m],
        "errors_mm": {
            str(crack_id): float(np.linalg.norm(result.offsets_m[k]) * 1000) for k, (crack_id, _) in enumerate(pairs)
        },
        "duplicates": duplicates,
        "false_findings": false_findings,
        "partly_seen_cracks_found": partial,
        "length_errors": [float(e) for e in length_errors],
        "length_mean_abs_error": float(errors.mean()) if errors.size else float("nan"),
        "lengths_within_10_percent": float(np.mean(errors <= 0.10)) if errors.size else float("nan"),
    }


def summarise(rows: list[dict]) -> dict:
    """Pooled figures over a group of rows of one method."""
    found = sum(r["found"] for r in rows)
    errors = [e for r in rows for e in r["errors_mm"].values()]
    lengths = np.abs([e for r in rows for e in r["length_errors"]])
    squared = [np.square(r["rmse_xyz_mm"]) * r["found"] for r in rows if r["found"]]
    return {
        "flights": len(rows),
        "shown": sum(r["cracks_shown"] for r in rows),
        "found": found,
        "missed": sum(r["missed"] for r in rows),
        "duplicates": sum(r["duplicates"] for r in rows),
        "false_findings": sum(r["false_findings"] for r in rows),
        "mean_error_mm": float(np.mean(errors)) if errors else float("nan"),
        "rmse_xyz_mm": (np.sqrt(np.sum(squared, axis=0) / found).tolist() if found else [float("nan")] * 3),
        "length_mean_abs_error": float(lengths.mean()) if lengths.size else float("nan"),
        "lengths_within_10_percent": float(np.mean(lengths <= 0.10)) if lengths.size else float("nan"),
        "seconds_per_frame": float(np.mean([r["seconds_per_frame"] for r in rows])),
    }


def common_error(rows: list[dict]) -> dict:
    """Mean 3D error of each method over the cracks that both methods found, flight by flight."""
    by_flight: dict[tuple, dict] = {}
    for r in rows:
        key = (r["trajectory"], r["seed"], r["standoff_m"], r["depth_noise_per_m2"], r["depth"])
        by_flight.setdefault(key, {})[r["method"]] = r["errors_mm"]
    shared = {m: [] for m in METHODS}
    for errors in by_flight.values():
        if len(errors) < 2:
            continue
        for crack in set(errors["ACIS"]) & set(errors["IIW"]):
            for m in METHODS:
                shared[m].append(errors[m][crack])
    return {m: (float(np.mean(v)) if v else float("nan")) for m, v in shared.items()} | {"cracks": len(shared["IIW"])}


def plot_error_vs_standoff(summary: dict, path: Path) -> None:
    """Mean 3D error against standoff, one line per method and trajectory, drawn with OpenCV (log-scaled y)."""
    width, height, left, right, top, bottom = 760, 440, 80, 200, 40, 60
    image = np.full((height, width, 3), 255, np.uint8)
    lows, highs = np.log10(0.5), np.log10(200.0)

    def point(standoff: float, error_mm: float) -> tuple[int, int]:
        x = left + (standoff - 0.4) / (2.1 - 0.4) * (width - left - right)
        y = top + (highs - np.log10(max(error_mm, 0.5))) / (highs - lows) * (height - top - bottom)
        return int(round(x)), int(round(y))

    black, grey = (0, 0, 0), (200, 200, 200)
    for value in (1, 2, 5, 10, 20, 50, 100, 200):
        _, y = point(0.4, value)
        cv2.line(image, (left, y), (width - right, y), grey, 1)
        cv2.putText(image, f"{value}", (left - 40, y + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45, black, 1, cv2.LINE_AA)
    for standoff in STANDOFFS_M:
        x, _ = point(standoff, 1.0)
        cv2.line(image, (x, top), (x, height - bottom), grey, 1)
        cv2.putText(
            image,
            f"{standoff:g} m",
            (x - 18, height - bottom + 22),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            black,
            1,
            cv2.LINE_AA,
        )
    cv2.rectangle(image, (left, top), (width - right, height - bottom), black, 1)
    cv2.putText(
        image,
        "mean 3D error (mm, log) vs standoff",
        (left, top - 14),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.55,
        black,
        1,
        cv2.LINE_AA,
    )
    colours = {"ACIS": (40, 40, 220), "IIW": (200, 120, 0)}  # BGR: red and blue
    legend_y = top + 10
    for method in METHODS:
        for trajectory, dashed in (("line", False), ("zigzag", True)):
            series = [
                (s, summary["by_standoff"][f"{method} {trajectory} {s:g}"]["mean_error_mm"])
                for s in STANDOFFS_M
                if f"{method} {trajectory} {s:g}" in summary["by_standoff"]
            ]
            series = [(s, e) for s, e in series if np.isfinite(e)]
            points = [point(s, e) for s, e in series]
            for a, b in zip(points, points[1:], strict=False):
                if dashed:
                    for t in np.linspace(0, 1, 12)[::2]:
                        p0 = (int(a[0] + (b[0] - a[0]) * t), int(a[1] + (b[1] - a[1]) * t))
                        t1 = min(t + 1 / 11, 1)
                        p1 = (int(a[0] + (b[0] - a[0]) * t1), int(a[1] + (b[1] - a[1]) * t1))
                        cv2.line(image, p0, p1, colours[method], 2, cv2.LINE_AA)
                else:
                    cv2.line(image, a, b, colours[method], 2, cv2.LINE_AA)
            for p in points:
                cv2.circle(image, p, 4, colours[method], -1, cv2.LINE_AA)
            x0 = width - right + 15
            cv2.line(image, (x0, legend_y), (x0 + 30, legend_y), colours[method], 2, cv2.LINE_AA)
            cv2.putText(
                image,
                f"{method} {trajectory}{' (dashed)' if dashed else ''}",
                (x0 + 36, legend_y + 5),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.42,
                black,
                1,
                cv2.LINE_AA,
            )
            legend_y += 22
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), image)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[100])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--quick", action="store_true", help="1 m only, one seed: a smoke run")
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("results") / "localization.json")
    parser.add_argument("--plot", type=Path, default=ROOT / "docs" / "images" / "localization-error-vs-standoff.png")
    args = parser.parse_args()
    seeds = args.seeds[:1] if args.quick else args.seeds
    plans = []
    for trajectory in ("line", "zigzag"):
        for standoff in (1.0,) if args.quick else STANDOFFS_M:
            plans += [(trajectory, seed, RenderOptions(standoff_m=standoff)) for seed in seeds]
        if not args.quick:
            plans += [
                (trajectory, seeds[0], RenderOptions(depth_noise_per_m2=DEPTH_NOISE_PER_M2 * k))
                for k in NOISE_MULTIPLES
            ]
        plans.append((trajectory, seeds[0], RenderOptions(stereo_baseline_m=STEREO_BASELINE_M, depth=False)))
    rows = []
    for number, (trajectory, seed, options) in enumerate(plans, start=1):
        flight_rows = run_flight(trajectory=trajectory, seed=seed, frames=args.frames, options=options)
        rows += flight_rows
        described = (
            f"{trajectory} seed {seed} {options.standoff_m:g} m noise {options.depth_noise_per_m2:g}"
            f"{' stereo' if not options.depth else ''}"
        )
        print(
            f"[{number}/{len(plans)}] {described}: "
            + "; ".join(
                f"{r['method']} {r['found']}/{r['cracks_shown']} found, {r['mean_error_mm']:.1f} mm, "
                f"{r['duplicates']} dup, {r['false_findings']} false"
                for r in flight_rows
            ),
            flush=True,
        )
    rgbd = [r for r in rows if r["depth"] == "rgbd"]
    nominal = [r for r in rgbd if r["depth_noise_per_m2"] == DEPTH_NOISE_PER_M2]
    summary = {
        "date": date.today().isoformat(),
        "machine": machine_description(),
        "frames": args.frames,
        "seeds": seeds,
        "at_1m": {},
        "by_standoff": {},
        "by_noise": {},
        "stereo_1m": {},
    }
    for method in METHODS:
        mine = [r for r in nominal if r["method"] == method]
        for trajectory in ("line", "zigzag"):
            one_metre = [r for r in mine if r["standoff_m"] == 1.0 and r["trajectory"] == trajectory]
            summary["at_1m"][f"{method} {trajectory}"] = summarise(one_metre)
            for standoff in STANDOFFS_M:
                group = [r for r in mine if r["standoff_m"] == standoff and r["trajectory"] == trajectory]
                if group:
                    summary["by_standoff"][f"{method} {trajectory} {standoff:g}"] = summarise(group)
        summary["at_1m"][method] = summarise([r for r in mine if r["standoff_m"] == 1.0])
        for k in (1.0, *NOISE_MULTIPLES):
            group = [
                r
                for r in rgbd
                if r["method"] == method
                and r["standoff_m"] == 1.0
                and np.isclose(r["depth_noise_per_m2"], DEPTH_NOISE_PER_M2 * k)
                and r["seed"] == seeds[0]
            ]
            if group:
                summary["by_noise"][f"{method} {k:g}x"] = summarise(group)
        summary["stereo_1m"][method] = summarise([r for r in rows if r["depth"] == "stereo" and r["method"] == method])
    summary["at_1m"]["both_found"] = common_error([r for r in nominal if r["standoff_m"] == 1.0])
    for key, s in summary["at_1m"].items():
        if key in METHODS:
            print(
                f"{key} at 1 m: {s['found']}/{s['shown']} found, mean 3D error {s['mean_error_mm']:.1f} mm, RMSE "
                f"{'/'.join(f'{v:.1f}' for v in s['rmse_xyz_mm'])} mm, {s['duplicates']} duplicates, lengths "
                f"within 10%: {s['lengths_within_10_percent']:.0%}"
            )
    print("on the cracks both found at 1 m:", summary["at_1m"]["both_found"])
    summary["runs"] = rows
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(summary, indent=2) + "\n")
    if not args.quick:
        plot_error_vs_standoff(summary, args.plot)


if __name__ == "__main__":
    main()
