"""The size an incoming PNG or JPEG declares in its header, read before any decoding: a small file can declare a
huge image, and decoding it first would allocate all of it."""

from __future__ import annotations

import struct
from pathlib import Path

from iiw.server.errors import BadInput

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
# Start-of-frame markers (baseline, progressive, lossless, ...), not DHT (C4), JPG (C8) or DAC (CC).
_JPEG_FRAME_MARKERS = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
HEADER_READ_BYTES = 1 << 20  # enough for the EXIF blocks and thumbnails a JPEG may carry before its frame header


def declared_size(data: bytes | memoryview) -> tuple[int, int] | None:
    """(width, height) in pixels from a PNG's IHDR or a JPEG's start-of-frame segment; None when `data` is neither,
    or ends before saying."""
    data = bytes(data[:HEADER_READ_BYTES])
    if data.startswith(PNG_SIGNATURE) and len(data) >= 24 and data[12:16] == b"IHDR":
        width, height = struct.unpack(">II", data[16:24])
        return width, height
    if not data.startswith(b"\xff\xd8"):
        return None
    at = 2
    while at + 4 <= len(data):
        if data[at] != 0xFF:
            return None
        marker = data[at + 1]
        if marker == 0xFF:  # fill byte
            at += 1
            continue
        if marker in (0x01, *range(0xD0, 0xD8)):  # segments without a length
            at += 2
            continue
        (length,) = struct.unpack(">H", data[at + 2 : at + 4])
        if marker in _JPEG_FRAME_MARKERS:
            if at + 9 > len(data):
                return None
            height, width = struct.unpack(">HH", data[at + 5 : at + 9])
            return width, height
        at += 2 + length
    return None


def check_pixels(size: tuple[int, int], *, max_pixels: int, what: str) -> None:
    """BadInput when an image of `size` (width, height) has more than `max_pixels` pixels."""
    width, height = size
    if width * height > max_pixels:
        raise BadInput(f"{what} is {width}x{height}, more than {max_pixels} pixels (IIW_MAX_IMAGE_PIXELS)")


def check_image_files(folder: Path, *, max_pixels: int) -> None:
    """Check every PNG and JPEG under `folder` by its header (paths in messages are relative to `folder`)."""
    for path in sorted(folder.rglob("*")):
        if path.suffix.lower() in IMAGE_SUFFIXES and path.is_file():
            with open(path, "rb") as image:
                size = declared_size(image.read(HEADER_READ_BYTES))
            if size is not None:
                check_pixels(size, max_pixels=max_pixels, what=f"the image {path.relative_to(folder).as_posix()}")
