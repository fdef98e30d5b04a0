"""Frame images and per-flight artefacts on disk, under the data dir. Paths in the database are relative to it."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from server.errors import NotFound

JPEG_QUALITY = 92
STRUCTURE_FILE = "structure.npz"


def encode_jpeg(rgb: np.ndarray) -> bytes:
    """(H, W, 3) uint8 RGB -> JPEG bytes."""
    ok, data = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise RuntimeError("OpenCV could not encode a JPEG")
    return data.tobytes()


def encode_mask_png(mask: np.ndarray) -> bytes:
    """(h, w) bool -> binary PNG bytes (255 = defect)."""
    ok, data = cv2.imencode(".png", mask.astype(np.uint8) * 255)
    if not ok:
        raise RuntimeError("OpenCV could not encode a PNG")
    return data.tobytes()


def decode_mask_png(data: bytes) -> np.ndarray:
    """Binary PNG bytes -> (h, w) bool."""
    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE) > 127


class FlightStore:
    """The artefact folder of one flight: frames/NNNNNN.jpg, frames/NNNNNN_depth.png (mm), structure.npz.

    Paths handed out are relative to the data dir and name the final folder. During an ingest the files go to
    `staging` (a sibling folder renamed into place at commit), so the paths stay valid after the rename.
    """

    def __init__(self, data_dir: Path, artefact_dir: str, *, staging: Path | None = None):
        self.data_dir = data_dir
        self.relative = artefact_dir
        self.root = staging or data_dir / artefact_dir

    def colour_path(self, index: int) -> str:
        return f"{self.relative}/frames/{index:06d}.jpg"

    def depth_path(self, index: int) -> str:
        return f"{self.relative}/frames/{index:06d}_depth.png"

    def save_frame(self, index: int, colour: np.ndarray, depth: np.ndarray | None) -> tuple[str, str | None]:
        """Write a frame's colour (JPEG) and depth (16-bit PNG, millimetres); returns their relative paths."""
        (self.root / "frames").mkdir(parents=True, exist_ok=True)
        (self.root / "frames" / f"{index:06d}.jpg").write_bytes(encode_jpeg(colour))
        if depth is None:
            return self.colour_path(index), None
        millimetres = np.clip(np.round(depth * 1000.0), 0, 65535).astype(np.uint16)
        if not cv2.imwrite(str(self.root / "frames" / f"{index:06d}_depth.png"), millimetres):
            raise OSError(f"could not write the depth frame {index} under {self.root}")
        return self.colour_path(index), self.depth_path(index)

    def save_structure(self, points: np.ndarray, colours: np.ndarray) -> None:
        self.root.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(self.root / STRUCTURE_FILE, points=points, colours=colours)

    def load_structure(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) float32 world points and (N, 3) uint8 colours of the flight's fused point cloud."""
        path = self.root / STRUCTURE_FILE
        if not path.is_file():
            raise NotFound(f"flight artefacts are missing: {path}")
        with np.load(path) as data:
            return data["points"], data["colours"]


def read_bytes(data_dir: Path, relative: str) -> bytes:
    path = data_dir / relative
    if not path.is_file():
        raise NotFound(f"stored image is missing: {path}")
    return path.read_bytes()


def load_colour(data_dir: Path, relative: str) -> np.ndarray:
    """A stored colour frame as (H, W, 3) uint8 RGB."""
    image = cv2.imdecode(np.frombuffer(read_bytes(data_dir, relative), np.uint8), cv2.IMREAD_COLOR)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
