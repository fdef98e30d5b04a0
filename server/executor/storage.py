"""Reading stored frames from shared storage: the data dir itself, another path, or any fsspec URL (s3://, gs://,
file://, memory://...) that mirrors the data dir's layout, so Dask workers on other machines can read them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iiw.pipelines.frames import Frame
from iiw.server.errors import NotFound
from iiw.server.frames.storage import decode_colour, decode_depth


@dataclass(frozen=True)
class StoredFrame:
    """What a worker needs to load one stored frame: index, time, pose and image paths relative to the storage."""

    index: int
    timestamp: float
    body_to_world: tuple[tuple[float, ...], ...]
    colour_path: str
    depth_path: str | None
    right_path: str | None = None

    @classmethod
    def of(cls, row) -> StoredFrame:
        """From a server.models.Frame row."""
        return cls(
            index=row.index,
            timestamp=row.timestamp,
            body_to_world=tuple(map(tuple, row.body_to_world)),
            colour_path=row.colour_path,
            depth_path=row.depth_path,
            right_path=getattr(row, "right_path", None),
        )


@dataclass(frozen=True)
class FrameStorage:
    """The root every StoredFrame path is relative to: a local folder or an fsspec URL."""

    root: str

    @property
    def is_url(self) -> bool:
        return "://" in self.root

    def read(self, relative: str) -> bytes:
        if not self.is_url:
            path = Path(self.root) / relative
            if not path.is_file():
                raise NotFound(f"stored image is missing: {path}")
            return path.read_bytes()
        import fsspec

        url = f"{self.root.rstrip('/')}/{relative}"
        try:
            with fsspec.open(url, "rb") as source:
                return source.read()
        except FileNotFoundError:
            raise NotFound(f"stored image is missing: {url}") from None

    def load(self, frame: StoredFrame) -> Frame:
        """The frame's images decoded, as pipelines.processing takes them."""
        where = self.root.rstrip("/")
        return Frame(
            index=frame.index,
            timestamp=frame.timestamp,
            colour=decode_colour(self.read(frame.colour_path), name=f"{where}/{frame.colour_path}"),
            depth=None
            if frame.depth_path is None
            else decode_depth(self.read(frame.depth_path), name=f"{where}/{frame.depth_path}"),
            body_to_world=np.asarray(frame.body_to_world, dtype=np.float64),
            right=None
            if frame.right_path is None
            else decode_colour(self.read(frame.right_path), name=f"{where}/{frame.right_path}"),
        )
