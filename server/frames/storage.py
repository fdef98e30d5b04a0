"""Frame images and per-flight artefacts on disk, under the data dir. Paths in the database are relative to it."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from iiw.server.errors import NotFound

JPEG_QUALITY = 92
STRUCTURE_FILE = "structure.npz"
STRUCTURE_MODEL_FILE = "structure_model.npz"


def encode_jpeg(rgb: np.ndarray) -> bytes:
    """(H, W, 3) uint8 RGB -> JPEG bytes."""
    ok, data = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise RuntimeError("OpenCV could not encode a JPEG")
    return data.tobytes()


def depth_millimetres(depth: np.ndarray) -> np.ndarray:
    """(H, W) float32 metres -> (H, W) uint16 millimetres (0 where missing), as frames are stored."""
    return np.clip(np.round(depth * 1000.0), 0, 65535).astype(np.uint16)


def encode_depth_png(depth: np.ndarray) -> bytes:
    """(H, W) float32 metres -> 16-bit PNG bytes in millimetres (0 where missing), as frames are stored."""
    return encode_depth_millimetres(depth_millimetres(depth))


def encode_depth_millimetres(millimetres: np.ndarray) -> bytes:
    """(H, W) uint16 millimetres -> 16-bit PNG bytes."""
    ok, data = cv2.imencode(".png", millimetres)
    if not ok:
        raise OSError("OpenCV could not encode a depth PNG")
    return data.tobytes()


def encode_mask_png(mask: np.ndarray) -> bytes:
    """(h, w) bool -> binary PNG bytes (255 = defect)."""
    ok, data = cv2.imencode(".png", mask.astype(np.uint8) * 255)
    if not ok:
        raise RuntimeError("OpenCV could not encode a PNG")
    return data.tobytes()


def decode_mask_png(data: bytes) -> np.ndarray:
    """Binary PNG bytes -> (h, w) bool."""
    grey = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
    if grey is None:
        raise ValueError("not a PNG mask")
    return grey > 127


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
        depth_png = None if depth is None else encode_depth_png(depth)
        return self.save_encoded_frame(index, colour_jpeg=encode_jpeg(colour), depth_png=depth_png)

    def save_encoded_frame(self, index: int, *, colour_jpeg: bytes, depth_png: bytes | None) -> tuple[str, str | None]:
        """save_frame for images already encoded as stored (a live frame's depth arrives as a millimetre PNG, and
        encoding it again would cost a tenth of a second a frame)."""
        (self.root / "frames").mkdir(parents=True, exist_ok=True)
        (self.root / "frames" / f"{index:06d}.jpg").write_bytes(colour_jpeg)
        if depth_png is None:
            return self.colour_path(index), None
        (self.root / "frames" / f"{index:06d}_depth.png").write_bytes(depth_png)
        return self.colour_path(index), self.depth_path(index)

    def right_path(self, index: int) -> str:
        return f"{self.relative}/frames/{index:06d}_right.jpg"

    def save_right(self, index: int, right: np.ndarray) -> str:
        """Write the right image of a stereo frame (JPEG); returns its relative path."""
        return self.save_encoded_right(index, encode_jpeg(right))

    def save_encoded_right(self, index: int, right_jpeg: bytes) -> str:
        """save_right for a right image already encoded as stored."""
        (self.root / "frames").mkdir(parents=True, exist_ok=True)
        (self.root / "frames" / f"{index:06d}_right.jpg").write_bytes(right_jpeg)
        return self.right_path(index)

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

    def save_structure_model(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        """A loaded structure model (pipelines.recordings.structure_model), world metres, for the 3D scene."""
        self.root.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(self.root / STRUCTURE_MODEL_FILE, vertices=vertices, faces=faces)

    def load_structure_model(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(N, 3) float32 vertices and (M, 3) int32 faces of the flight's structure model, None without one."""
        path = self.root / STRUCTURE_MODEL_FILE
        if not path.is_file():
            return None
        with np.load(path) as data:
            return data["vertices"], data["faces"]


def read_bytes(data_dir: Path, relative: str) -> bytes:
    path = data_dir / relative
    if not path.is_file():
        raise NotFound(f"stored image is missing: {path}")
    return path.read_bytes()


def load_colour(data_dir: Path, relative: str) -> np.ndarray:
    """A stored colour frame as (H, W, 3) uint8 RGB."""
    return decode_colour(read_bytes(data_dir, relative), name=str(data_dir / relative))


def load_depth(data_dir: Path, relative: str) -> np.ndarray:
    """A stored depth frame (16-bit PNG, millimetres) as (H, W) float32 metres, 0 where missing."""
    return decode_depth(read_bytes(data_dir, relative), name=str(data_dir / relative))


def decode_colour(data: bytes, *, name: str) -> np.ndarray:
    """A stored colour frame's JPEG bytes as (H, W, 3) uint8 RGB; `name` says where they came from."""
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise NotFound(f"stored image is unreadable: {name}")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def decode_depth(data: bytes, *, name: str) -> np.ndarray:
    """A stored depth frame's 16-bit PNG bytes (millimetres) as (H, W) float32 metres, 0 where missing."""
    return decode_depth_millimetres(data, name=name).astype(np.float32) / np.float32(1000.0)


def decode_depth_millimetres(data: bytes, *, name: str) -> np.ndarray:
    """A stored depth frame's 16-bit PNG bytes as (H, W) uint16 millimetres; `name` says where they came from."""
    millimetres = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if millimetres is None or millimetres.dtype != np.uint16 or millimetres.ndim != 2:
        raise NotFound(f"stored depth image is unreadable: {name}")
    return millimetres
