"""A short recording that is out of the detectors' domain and keeps a calendar clock, built from the native sample:
every depth frame becomes a desk's edge (two flat surfaces half a metre apart, as an office shows), and every
time moves to the TUM RGB-D fr1 desk recording's Unix time, so its ingest judges it out of domain and dates it by
its own clock."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path

import cv2
import numpy as np

# fr1 desk's first frame, 2011-05-10 12:44:13.36 UTC, as a Unix time (s).
TUM_CLOCK_S = 1305031453.36
TUM_DATE = datetime(2011, 5, 10, 12, 44, 13, 360000, tzinfo=UTC)
NEAR_MM, FAR_MM = 1000, 1500


def write_office_recording(out: Path, *, frames: int = 3) -> Path:
    """The native sample flight (line, seed 1, `frames` frames) at `out`, with its depth and clock replaced."""
    from iiw.server.cli_commands import write_sample_flight

    recording = write_sample_flight(out, trajectory="line", seed=1, frames=frames, layout="native")
    manifest = json.loads((recording / "manifest.json").read_text())
    for frame in manifest["frames"]:
        frame["timestamp"] += TUM_CLOCK_S
    (recording / "manifest.json").write_text(json.dumps(manifest, indent=2))
    poses = (recording / "poses.txt").read_text().split("\n")
    moved = [f"{float(t) + TUM_CLOCK_S:.6f} {rest}" for t, rest in (line.split(" ", 1) for line in poses if line)]
    (recording / "poses.txt").write_text("\n".join(moved) + "\n")
    for png in sorted((recording / "depth").glob("*.png")):
        height, width = cv2.imread(str(png), cv2.IMREAD_UNCHANGED).shape
        desk_edge = np.where(np.arange(width) < width // 2, NEAR_MM, FAR_MM).astype(np.uint16)
        cv2.imwrite(str(png), np.tile(desk_edge, (height, 1)))
    return recording
