"""A frame written as its flight keeps it, and read back as every later run reads it.

Colour and right images are stored as JPEG and depth as a millimetre PNG, so the stored frame is not the frame
that arrived. Processing the decoded stored images at ingest (and in live sessions) makes run 1 find exactly what a
later run of the same pipeline over the stored frames finds.
"""

from __future__ import annotations

from dataclasses import dataclass

from iiw.pipelines.frames import Frame
from iiw.server.frames.storage import FlightStore, decode_colour, decode_depth, encode_depth_png, encode_jpeg


@dataclass(frozen=True)
class StoredImages:
    """Where a stored frame's images are, relative to the data dir (None for a part the frame does not have)."""

    colour_path: str
    depth_path: str | None
    right_path: str | None


def store_frame(
    store: FlightStore, frame: Frame, *, index: int, colour_jpeg: bytes | None = None, depth_png: bytes | None = None
) -> tuple[StoredImages, Frame]:
    """Write `frame` as the flight's frame `index` and return where its images went and the frame as it was
    stored (images decoded from the bytes written; index, time and pose as given).

    colour_jpeg, depth_png: the frame's images already in stored form (as a live message may carry them), written
    as they are instead of being encoded again.
    """
    colour_jpeg = colour_jpeg or encode_jpeg(frame.colour)
    if depth_png is None and frame.depth is not None:
        depth_png = encode_depth_png(frame.depth)
    colour_path, depth_path = store.save_encoded_frame(index, colour_jpeg=colour_jpeg, depth_png=depth_png)
    right_path, right = None, None
    if frame.right is not None:
        right_jpeg = encode_jpeg(frame.right)
        right_path = store.save_encoded_right(index, right_jpeg)
        right = decode_colour(right_jpeg, name=right_path)
    # save_encoded_frame names a depth path exactly when it was given depth to store.
    depth = None if depth_png is None or depth_path is None else decode_depth(depth_png, name=depth_path)
    stored = Frame(
        index=index,
        timestamp=frame.timestamp,
        colour=decode_colour(colour_jpeg, name=colour_path),
        depth=depth,
        body_to_world=frame.body_to_world,
        right=right,
    )
    return StoredImages(colour_path=colour_path, depth_path=depth_path, right_path=right_path), stored
