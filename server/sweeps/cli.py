"""`iiw sample-sweep OUT`: a sample light sweep as PNG images plus its ground truth (pixels)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2

from iiw.pipelines.sample.sweep import generate_sweep
from iiw.server.errors import BadInput


def add_commands(command) -> None:
    sweep = command(
        "sample-sweep",
        sample_sweep,
        "Write a sample light sweep (one spot, the light turned around it) with ground truth.",
    )
    sweep.add_argument("out", type=Path, help="folder to create (must not exist or be empty)")
    sweep.add_argument("--seed", type=int, default=0, help="random seed: the same seed writes the same sweep")
    sweep.add_argument("--lights", type=int, default=8, help="number of light directions (default 8)")


def sample_sweep(args: argparse.Namespace) -> int:
    out: Path = args.out
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise BadInput(f"{out}: exists and is not an empty folder")
    sweep = generate_sweep(seed=args.seed, lights=args.lights)
    out.mkdir(parents=True, exist_ok=True)
    names = []
    for k, (image, azimuth) in enumerate(zip(sweep.images, sweep.azimuths_deg, strict=True)):
        names.append(f"light_{k:02d}_{int(round(azimuth)):03d}deg.png")
        cv2.imwrite(str(out / names[-1]), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    truth = {
        "images": names,
        "light_azimuths_deg": sweep.azimuths_deg.tolist(),
        "units": "pixels",
        "rivets": [{"x": float(x), "y": float(y), "radius": sweep.rivet_radius_px} for x, y in sweep.rivets],
        "cracks": [{"polyline": points.round(3).tolist(), "width": width} for points, width in sweep.cracks],
        "scratches": [{"polyline": points.round(3).tolist(), "width": width} for points, width in sweep.scratches],
    }
    (out / "ground_truth.json").write_text(json.dumps(truth, indent=1) + "\n")
    print(out)
    return 0
