"""The aircraft-skin defect sets (YOLO labels, boxes or polygons) as arrays: decoded once, cached under /tmp.

No torch here: the benchmark reads the validation set through the same code.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import cv2
import numpy as np

CLASS_NAMES = ("crack", "dent", "missing-head", "paint-off", "scratch")


def read_labels(path: Path) -> np.ndarray:
    """(K, 5) float32 rows (class, x0, y0, x1, y1) normalised to [0, 1] from a YOLO label file.

    A line is `cls cx cy w h` (box) or `cls x1 y1 x2 y2 ...` (polygon, reduced to its bounding box).
    """
    rows = []
    for line in path.read_text().splitlines() if path.exists() else []:
        values = [float(v) for v in line.split()]
        if len(values) < 5:
            continue
        cls, coords = int(values[0]), values[1:]
        if len(coords) == 4:
            cx, cy, w, h = coords
            box = (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)
        else:
            xs, ys = coords[0::2], coords[1::2]
            box = (min(xs), min(ys), max(xs), max(ys))
        rows.append((cls, *np.clip(box, 0.0, 1.0)))
    return np.array(rows, dtype=np.float32).reshape(-1, 5)


def image_paths(folder: Path) -> list[Path]:
    return sorted((folder / "images").glob("*.jpg"))


def load_set(folder: Path, size: int, cache_dir: Path = Path("/tmp/iiw_train_cache")) -> tuple[np.ndarray, list]:
    """(images (N, size, size, 3) uint8 RGB resized, boxes: list of (K, 5) normalised label arrays), cached."""
    paths = image_paths(folder)
    key = hashlib.sha1(f"{folder.resolve()}|{size}|{len(paths)}".encode()).hexdigest()[:12]
    cache = cache_dir / f"skin_{folder.name}_{size}_{key}.npz"
    if cache.exists():
        data = np.load(cache, allow_pickle=True)
        # An object array of equally long label arrays is stored as one 3-D object array: cast each image's back.
        return data["images"], [np.asarray(b, dtype=np.float32).reshape(-1, 5) for b in data["boxes"]]
    images = np.zeros((len(paths), size, size, 3), dtype=np.uint8)
    boxes = []
    for i, path in enumerate(paths):
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        images[i] = cv2.resize(bgr, (size, size), interpolation=cv2.INTER_AREA)[..., ::-1]
        boxes.append(read_labels(folder / "labels" / f"{path.stem}.txt"))
    cache_dir.mkdir(parents=True, exist_ok=True)
    np.savez(cache, images=images, boxes=np.array(boxes, dtype=object))
    return images, boxes
