"""The shared crack-mask sets and their fixed train/test split (by source photo). No torch here: the benchmark
scores the test part with the same split the training left out.

Each shared folder is itself only the development half of its set (the held-out half is elsewhere and never
used); within it, a third of the source photos (chosen by a hash of the photo's name, so the split never
changes) are kept for testing and the rest train the crack-mask model.
"""

from __future__ import annotations

import math
import re
import zlib
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

# name, folder under the shared data, image pattern, how an item's name gives its source photo
_SETS = (
    ("cfd_crackforest", "cfd_crackforest", "*.jpg", lambda stem: stem),
    ("deepcrack_samples", "deepcrack_samples", "*.png", lambda stem: stem),
    ("uav75", "uav75", "*.jpg", lambda stem: re.match(r"[A-Za-z]+\d+", stem).group(0)),
    ("lmm_aiglern_trimm", "lmm_crack_patches/aiglern_trimm", "*.jpg", lambda stem: stem.rsplit("-", 1)[0]),
    ("lmm_gaps384", "lmm_crack_patches/gaps384", "*.jpg", lambda stem: stem.rsplit("-", 1)[0]),
    ("lmm_crack500", "lmm_crack_patches/crack500", "*.jpg", lambda stem: stem.rsplit("-", 1)[0]),
    ("lmm_shadowcrack", "lmm_crack_patches/shadowcrack", "*.jpg", lambda stem: stem.rsplit("-", 1)[0]),
)
TEST_FRACTION = 1 / 3


@dataclass(frozen=True)
class CrackItem:
    image: Path
    mask: Path

    def load(self) -> tuple[np.ndarray, np.ndarray]:
        """(H, W, 3) uint8 RGB image and (H, W) bool crack mask."""
        bgr = cv2.imread(str(self.image), cv2.IMREAD_COLOR)
        mask = cv2.imread(str(self.mask), cv2.IMREAD_GRAYSCALE)
        if bgr is None or mask is None:
            raise FileNotFoundError(f"cannot read {self.image} or {self.mask}")
        return np.ascontiguousarray(bgr[..., ::-1]), mask > 127


def crack_sets(shared_data: Path) -> dict[str, dict[str, list[CrackItem]]]:
    """{set name: {"train": [...], "test": [...]}} for every shared crack-mask set present."""
    out = {}
    for name, folder, pattern, photo_of in _SETS:
        root = shared_data / folder
        if not (root / "images").is_dir():
            continue
        items = [
            CrackItem(path, root / "masks" / f"{path.stem}.png") for path in sorted((root / "images").glob(pattern))
        ]
        photos = sorted({photo_of(item.image.stem) for item in items}, key=lambda p: (zlib.crc32(p.encode()), p))
        test_photos = set(photos[: math.ceil(len(photos) * TEST_FRACTION)])
        out[name] = {
            "train": [item for item in items if photo_of(item.image.stem) not in test_photos],
            "test": [item for item in items if photo_of(item.image.stem) in test_photos],
        }
    return out
