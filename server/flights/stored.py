"""A frame written as its flight keeps it, and read back as every later run reads it.

Colour and right images are stored as JPEG and depth as a millimetre PNG, so the stored frame is not the frame
that arrived. Processing the decoded stored images at ingest (and in live sessions) makes run 1 find exactly what a
later run of the same pipeline over the stored frames finds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from iiw.pipelines.frame_policy import PosedFrame
from iiw.pipelines.frames import Frame
from iiw.pipelines.recordings.types import MillimetreDepth
from iiw.server.frames.storage import (
    FlightStore,
    decode_colour,
    depth_millimetres,
    encode_depth_millimetres,
    encode_jpeg,
)


@dataclass(frozen=True)
class StoredImages:
    """Where a stored frame's images are, relative to the data dir (None for a part the frame does not have)."""

    colour_path: str
    depth_path: str | None
    right_path: str | None


@dataclass(frozen=True)
class EncodedFrame:
    """A frame as it was stored, before its images are decoded again: what ingest hands between processes.

    index, timestamp (s), body_to_world ((4, 4) float64): as given. images: where they went. colour_jpeg,
    right_jpeg: the stored JPEG bytes (right None for a mono frame). depth_mm: (H, W) uint16 millimetres exactly as
    stored (0 where missing), None without depth.
    """

    index: int
    timestamp: float
    body_to_world: np.ndarray
    images: StoredImages
    colour_jpeg: bytes
    right_jpeg: bytes | None
    depth_mm: np.ndarray | None

    def depth(self) -> np.ndarray | None:
        """(H, W) float32 metres as a stored depth PNG decodes (decode_depth), None without depth."""
        return None if self.depth_mm is None else self.depth_mm.astype(np.float32) / np.float32(1000.0)

    def posed(self) -> PosedFrame:
        """The frame without its images: what a frame policy decides by."""
        return PosedFrame(
            index=self.index, timestamp=self.timestamp, depth=self.depth(), body_to_world=self.body_to_world
        )

    def decoded(self) -> Frame:
        """The frame as every later run reads it back: its stored images decoded."""
        right = None
        if self.right_jpeg is not None:
            assert self.images.right_path is not None
            right = decode_colour(self.right_jpeg, name=self.images.right_path)
        return Frame(
            index=self.index,
            timestamp=self.timestamp,
            colour=decode_colour(self.colour_jpeg, name=self.images.colour_path),
            depth=self.depth(),
            body_to_world=self.body_to_world,
            right=right,
        )


def write_frame(
    store: FlightStore,
    frame: Frame,
    *,
    index: int,
    colour_jpeg: bytes | None = None,
    exact_depth: MillimetreDepth | None = None,
) -> EncodedFrame:
    """Write `frame` as the flight's frame `index`; returns it as stored (images not decoded again).

    colour_jpeg: the frame's colour image already in stored form (as a live message may carry it), written as it
    is instead of being encoded again.
    exact_depth: the frame's depth as a millimetre PNG and the millimetres it holds (a recording's own millimetre
    depth file, a live message's depth part), written and kept as it is, neither encoded (a 16-bit PNG costs
    30 ms) nor converted from frame.depth, which it stands for (frame.depth may then be None).
    """
    colour_jpeg = colour_jpeg or encode_jpeg(frame.colour)
    depth_mm, depth_png = None, None
    if exact_depth is not None:
        depth_mm, depth_png = exact_depth.millimetres, exact_depth.png
    elif frame.depth is not None:
        depth_mm = depth_millimetres(frame.depth)
        depth_png = encode_depth_millimetres(depth_mm)
    colour_path, depth_path = store.save_encoded_frame(index, colour_jpeg=colour_jpeg, depth_png=depth_png)
    right_path, right_jpeg = None, None
    if frame.right is not None:
        right_jpeg = encode_jpeg(frame.right)
        right_path = store.save_encoded_right(index, right_jpeg)
    return EncodedFrame(
        index=index,
        timestamp=frame.timestamp,
        body_to_world=frame.body_to_world,
        images=StoredImages(colour_path=colour_path, depth_path=depth_path, right_path=right_path),
        colour_jpeg=colour_jpeg,
        right_jpeg=right_jpeg,
        # save_encoded_frame names a depth path exactly when it was given depth to store.
        depth_mm=None if depth_path is None else depth_mm,
    )
