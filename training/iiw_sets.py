"""The labelled image sets the IIW classifier is trained on and the IIW benchmark scores: real crack photos with
masks from the shared data folder, and sample-flight frames and light sweeps with masks drawn from ground truth.

Each real set is split in two halves by source photo (crops of one photo share a half): the classifier is
trained on the "train" half only, so the benchmark can also report the half it never saw.
"""

from __future__ import annotations

import re
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from iiw.pipelines.recordings.images import load_still

# name: (folder under the shared data, image glob, mask folder, how a crop's name ends)
REAL_SETS = {
    "cfd_crackforest": ("cfd_crackforest", "images/*.jpg", "masks"),
    "deepcrack_samples": ("deepcrack_samples", "images/*.png", "masks"),
    "uav75": ("uav75", "images/*.jpg", "masks"),
    "lmm_aiglern_trimm": ("lmm_crack_patches/aiglern_trimm", "images/*.jpg", "masks"),
    "lmm_gaps384": ("lmm_crack_patches/gaps384", "images/*.jpg", "masks"),
    "lmm_crack500": ("lmm_crack_patches/crack500", "images/*.jpg", "masks"),
    "lmm_shadowcrack": ("lmm_crack_patches/shadowcrack", "images/*.jpg", "masks"),
    "aircraft_skin_innovation_hangar": ("aircraft_skin_innovation_hangar", "images/*.jpg", "crack_masks_from_polygons"),
}
# Crops of one photo: "<photo>-<n>" (LMM patches) or "<photo><letter>" (UAV75).
_CROP_SUFFIX = re.compile(r"(-\d+|(?<=\d)[a-z])$")


@dataclass(frozen=True)
class Example:
    """One labelled image: RGB (H, W, 3) uint8 or a sweep (N, H, W, 3), crack mask (H, W) bool, optional
    scratch mask (H, W) bool (sweeps), and the detector scope it is meant for."""

    name: str
    image: np.ndarray
    cracks: np.ndarray
    scratches: np.ndarray | None
    scope: str


def half_of(stem: str) -> str:
    """'train' or 'test' for an image, fixed by its source photo's name."""
    photo = _CROP_SUFFIX.sub("", stem.split("_jpg.rf.")[0])
    return "train" if zlib.crc32(photo.encode()) % 2 == 0 else "test"


def real_examples(shared: Path, name: str, *, half: str | None = None, limit: int | None = None) -> Iterator[Example]:
    """The images of real set `name` that have a mask (only the given half when `half` is set)."""
    folder, pattern, masks = REAL_SETS[name]
    paths = [p for p in sorted((shared / folder).glob(pattern)) if (shared / folder / masks / f"{p.stem}.png").exists()]
    if half is not None:
        paths = [p for p in paths if half_of(p.stem) == half]
    for path in paths[:limit]:
        mask = cv2.imread(str(shared / folder / masks / f"{path.stem}.png"), cv2.IMREAD_GRAYSCALE) > 127
        yield Example(f"{name}/{path.stem}", load_still(path), mask, None, "image")


def polyline_mask(shape: tuple[int, int], polylines: list[tuple[np.ndarray, float]]) -> np.ndarray:
    """(H, W) bool: (N, 2) pixel polylines drawn with their widths in pixels."""
    canvas = np.zeros(shape, dtype=np.uint8)
    for points, width in polylines:
        cv2.polylines(
            canvas, [np.rint(points * 16).astype(np.int32)], False, 1, max(1, int(round(width))), cv2.LINE_8, 4
        )
    return canvas.astype(bool)


def sweep_examples(seeds) -> Iterator[Example]:
    """Sample light sweeps (pipelines/sample/sweep.py) with their crack and scratch masks, scope 'rivets'."""
    from iiw.pipelines.sample.sweep import generate_sweep

    for seed in seeds:
        sweep = generate_sweep(seed=seed)
        yield Example(f"sweep/{seed}", sweep.images, sweep.crack_mask, sweep.scratch_mask, "rivets")


def flight_frames(seeds, *, frames: int, randomised: bool = False) -> Iterator[tuple[Example, np.ndarray]]:
    """Frames of the sample flights (line and zigzag) of `seeds`, with crack masks drawn from the ground-truth
    polylines at their widths, scope 'rivets', and the (R, 2) pixel centres of the rivets well inside the view.

    randomised: each seed's flight varies everything pipelines.sample.variation draws, at the standoff the
    evidence model's flights give that seed (training.calibration_data.STANDOFFS_M, 0.5-2 m); otherwise the
    default 1 m flight."""
    from iiw.pipelines.evidence.visibility import project_points
    from iiw.pipelines.sample import Variation, generate_flight
    from iiw.pipelines.sample.options import RenderOptions
    from training.calibration_data import STANDOFFS_M

    for seed in seeds:
        variation, options = None, None
        if randomised:
            variation = Variation.draw(seed)
            options = RenderOptions(standoff_m=STANDOFFS_M[seed % len(STANDOFFS_M)])
        for trajectory in ("line", "zigzag"):
            flight = generate_flight(
                trajectory=trajectory, seed=seed, frames=frames, options=options, variation=variation
            )
            camera = flight.camera
            cracks = [d for d in flight.ground_truth["defects"] if d["kind"] == "crack"]
            rivets = np.array([r["position"] for r in flight.ground_truth["rivets"]])
            for frame in flight.frames():
                shape = frame.colour.shape[:2]
                # Masks follow the pose the frame was rendered from, not the recorded one with its navigation error.
                pose = frame.body_to_world if flight.true_body_poses is None else flight.true_body_poses[frame.index]
                camera_to_world = pose @ camera.camera_to_body
                camera_x = camera_to_world[0, 3]
                lines = []
                for crack in cracks:
                    polyline = np.array(crack["polyline"])
                    pixels_per_m = camera.fx / max(float(polyline[0, 0] - camera_x), 0.1)
                    pixels = project_points(polyline, camera=camera, camera_to_world=camera_to_world)[:, :2]
                    lines.append((pixels, crack["width_mm"] / 1000 * pixels_per_m))
                centres = project_points(rivets, camera=camera, camera_to_world=camera_to_world)[:, :2]
                inside = np.all((centres >= 4) & (centres < np.array(shape[::-1]) - 4), axis=1)
                name = f"flight/{trajectory}-s{seed}/{frame.index}"
                yield Example(name, frame.colour, polyline_mask(shape, lines), None, "rivets"), centres[inside]
