"""The shared crack-mask sets and their fixed train/test split (by source photo). No torch here: the benchmark
scores the test part with the same split the training left out.

Each shared folder is itself only the development half of its set (the held-out half is elsewhere and never
used); within it, a third of the source photos (chosen by a hash of the photo's name, so the split never
changes) are kept for testing and the rest train the crack-mask model. Training may set a share of its own
photos aside for validation (chosen by a second hash), to pick its checkpoint without looking at the test part.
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
_DISTRACTOR_GREY = 204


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

    def distractors(self) -> np.ndarray | None:
        """(H, W) bool pixels the set labels as a look-alike that is not a crack (UAV75's planking joints, grey
        204 in its original labels), or None where the set has no such label."""
        original = self.mask.parent.parent / "labels_orig" / self.mask.name
        if not original.is_file():
            return None
        label = cv2.imread(str(original), cv2.IMREAD_COLOR)
        return None if label is None else np.all(label == _DISTRACTOR_GREY, axis=2)


def crack_sets(shared_data: Path, *, validation_fraction: float = 0.0) -> dict[str, dict[str, list[CrackItem]]]:
    """{set name: {"train": [...], "test": [...], "validation": [...]}} for every shared crack-mask set present;
    "validation" holds `validation_fraction` of the train photos (rounded down, so a set of few photos keeps
    them all for training), which then leave "train"."""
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
        train_photos = sorted(
            (p for p in photos if p not in test_photos), key=lambda p: (zlib.crc32(f"validation {p}".encode()), p)
        )
        validation_photos = set(train_photos[: int(len(train_photos) * validation_fraction)])
        out[name] = {
            "train": [item for item in items if photo_of(item.image.stem) in set(train_photos) - validation_photos],
            "validation": [item for item in items if photo_of(item.image.stem) in validation_photos],
            "test": [item for item in items if photo_of(item.image.stem) in test_photos],
        }
    return out
