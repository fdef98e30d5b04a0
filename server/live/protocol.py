"""Encoding and decoding one live frame message: [4-byte big-endian header length][JSON header][parts...]."""

from __future__ import annotations

import json
import struct
import time
from dataclasses import dataclass

import cv2
import numpy as np
from pydantic import ValidationError

from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.recordings.types import MillimetreDepth
from iiw.server.errors import BadInput
from iiw.server.frames.storage import encode_jpeg
from iiw.server.images import declared_size
from iiw.server.live.schemas import DepthPart, FrameHeader, ImagePart

MAX_HEADER_BYTES = 64 * 1024


def encode_frame(frame: Frame, *, colour_format: str = "png", send_time: float | None = None) -> bytes:
    """The binary message for `frame` (colour PNG or JPEG, depth as 16-bit millimetre PNG, right if present). A
    JPEG is encoded as the console stores frames (server.frames.storage.encode_jpeg), so it is stored as it came
    and the live flight's frames are byte for byte those of an ingest of the same recording."""
    parts: list[bytes] = []

    def image(rgb: np.ndarray) -> dict:
        if colour_format == "png":
            ok, data = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
            if not ok:
                raise BadInput("a frame image could not be encoded")
            parts.append(data.tobytes())
        else:
            parts.append(encode_jpeg(rgb))
        return {"format": colour_format, "bytes": len(parts[-1])}

    header: dict = {
        "timestamp": float(frame.timestamp),
        "body_to_world": np.asarray(frame.body_to_world).tolist(),
        "colour": image(frame.colour),
        "sent_at": time.time() if send_time is None else send_time,
    }
    if frame.depth is not None:
        millimetres = np.clip(np.rint(np.nan_to_num(frame.depth) * 1000.0), 0, 65535).astype(np.uint16)
        ok, data = cv2.imencode(".png", millimetres)
        parts.append(data.tobytes())
        header["depth"] = {"format": "png16", "scale": 1000.0, "bytes": len(parts[-1])}
    if frame.right is not None:
        header["right"] = image(frame.right)
    text = json.dumps(header).encode()
    return struct.pack(">I", len(text)) + text + b"".join(parts)


def read_header(message: bytes) -> tuple[FrameHeader, int]:
    """The frame header and where its parts start; BadInput names what is malformed."""
    if len(message) < 4:
        raise BadInput("a frame message must start with a 4-byte header length")
    (length,) = struct.unpack(">I", message[:4])
    if length == 0 or length > MAX_HEADER_BYTES or 4 + length > len(message):
        raise BadInput(f"a frame header of {length} bytes does not fit the {len(message)}-byte message")
    try:
        header = FrameHeader.model_validate_json(message[4 : 4 + length])
    except ValidationError as error:
        first = error.errors()[0]
        raise BadInput(f"frame header: {'.'.join(map(str, first['loc'])) or 'header'}: {first['msg']}") from None
    sizes = [p.bytes for p in (header.colour, header.depth, header.right) if p is not None]
    if 4 + length + sum(sizes) != len(message):
        raise BadInput(f"frame parts declare {sum(sizes)} bytes but the message carries {len(message) - 4 - length}")
    return header, 4 + length


@dataclass(frozen=True)
class StorableParts:
    """The parts of a frame message that are already in the form FlightStore keeps: a JPEG colour image and a
    millimetre depth PNG with the millimetres it holds (None where the message's part is in another form and must
    be encoded)."""

    colour_jpeg: bytes | None
    depth: MillimetreDepth | None


def decode_message(message: bytes, *, camera: CameraModel, index: int) -> tuple[Frame, StorableParts]:
    """The Frame in a binary message, checked against the session's camera (BadInput says what is wrong), and
    the parts that can be stored as they came."""
    header, offset = read_header(message)
    kept: dict[str, bytes] = {}

    def take(part: ImagePart | DepthPart) -> np.ndarray:
        nonlocal offset
        # Checked from the header before decoding: a small message can declare an image of gigabytes.
        declared = declared_size(memoryview(message)[offset : offset + part.bytes])
        if declared != (camera.width, camera.height):
            said = "is not a PNG or JPEG" if declared is None else "declares {}x{}".format(*declared)
            raise BadInput(f"frame {index}: an image part {said}, the camera is {camera.width}x{camera.height}")
        data = np.frombuffer(message, dtype=np.uint8, count=part.bytes, offset=offset)
        if (part is header.colour and part.format == "jpeg") or (part is header.depth and part.scale == 1000.0):
            kept["colour" if part is header.colour else "depth"] = message[offset : offset + part.bytes]
        offset += part.bytes
        image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        if image is None:
            raise BadInput(f"frame {index}: an image part does not decode as {part.format}")
        if image.shape[:2] != (camera.height, camera.width):
            raise BadInput(
                f"frame {index}: an image is {image.shape[1]}x{image.shape[0]}, the camera is "
                f"{camera.width}x{camera.height}"
            )
        return image

    colour = take(header.colour)
    if colour.ndim != 3 or colour.dtype != np.uint8:
        raise BadInput(f"frame {index}: the colour image must be 8-bit colour")
    depth, exact_depth = None, None
    if header.depth is not None:
        raw = take(header.depth)
        if raw.ndim != 2 or raw.dtype != np.uint16:
            raise BadInput(f"frame {index}: depth must be a 16-bit single-channel PNG")
        depth = raw.astype(np.float32) / np.float32(header.depth.scale)
        if "depth" in kept:
            exact_depth = MillimetreDepth(png=kept["depth"], millimetres=raw)
    right = None
    if header.right is not None:
        right = cv2.cvtColor(take(header.right)[:, :, :3], cv2.COLOR_BGR2RGB)
    frame = Frame(
        index=index,
        timestamp=header.timestamp,
        colour=cv2.cvtColor(colour[:, :, :3], cv2.COLOR_BGR2RGB),
        depth=depth,
        body_to_world=np.asarray(header.body_to_world, dtype=np.float64),
        right=right,
    )
    return frame, StorableParts(colour_jpeg=kept.get("colour"), depth=exact_depth)
