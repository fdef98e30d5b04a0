"""The viser client, served by the console as separate same-origin files under a strict Content-Security-Policy.

viser ships its client as one HTML page whose inline script unpacks the bundle (zstd, in WebAssembly) and runs it as
another inline script. Under that page a `?websocket=` query, or any server it is pointed at, runs whatever the
server sends (viser's RunJavascriptMessage is `Function(source)()`) on the console's origin. Here the bundle is
unpacked once on the server into its style sheet, its script and the zstd module, and the console's own page loads
them with a policy that allows no inline or evaluated script (so server-sent JavaScript never runs) and no
connection but to the console itself (so the viewer only ever talks to the console's proxy).
"""

from __future__ import annotations

import gzip
import html
import json
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import viser
import zstandard

VISER_CLIENT_HTML = Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"
ASSET_PREFIX = "/scene-client"
# The viser client's build encodes binary data with this 88-character alphabet, 4 bytes in 5 characters.
_ALPHABET = "!#$%()*+,-./0123456789:;=?@ABCDEFGHIJKLMNOPQRSTUVWXYZ[\\]^_abcdefghijklmnopqrstuvwxyz{|}~"

SCENE_POLICY = (
    "default-src 'none'; script-src 'self' 'wasm-unsafe-eval'; worker-src blob:; connect-src 'self' data:; "
    "style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; font-src 'self' data:; media-src 'self' blob:; "
    "object-src 'none'; base-uri 'none'; form-action 'none'; frame-ancestors 'self'"
)
"""The scene page's policy. The flight page frames it (frame-ancestors 'self'); the client's styles are set inline
by its UI library; 'wasm-unsafe-eval' compiles WebAssembly and allows no JavaScript eval; the client fetches a
WebAssembly decoder it carries as a data: URL (connect-src data:, which reaches no server)."""

PAGE = f"""<!doctype html>
<html lang="en">
<head>
  <meta charset="utf-8">
  <meta name="viewport" content="width=device-width, initial-scale=1">
  <title>3D scene</title>
  <link rel="stylesheet" href="{ASSET_PREFIX}/viser.css">
  <script type="module" src="{ASSET_PREFIX}/loader.js"></script>
</head>
<body><div id="root"></div></body>
</html>
"""

LOADER = f"""// Publish the zstd module the client decompresses messages with, then start the client (viser's own
// single-file loader does the same from inline script).
globalThis.__viserZstdWasm = await WebAssembly.compileStreaming(fetch("{ASSET_PREFIX}/zstd.wasm"));
await import("{ASSET_PREFIX}/viser.js");
"""


@dataclass(frozen=True)
class ClientAsset:
    body: bytes
    media_type: str


@lru_cache(maxsize=1)
def client_assets() -> dict[str, ClientAsset]:
    """The files under ASSET_PREFIX by name, unpacked from the installed viser's single-file client."""
    page = VISER_CLIENT_HTML.read_text(encoding="utf-8")
    bundle = re.search(r'<script data-p="(.*?)" data-ss="(\d+)" data-cs="(\d+)">(.*?)</script>', page, re.S)
    if bundle is None:
        raise RuntimeError(f"{VISER_CLIENT_HTML} is not the single-file viser client this console knows how to serve")
    packed, style_size, code_size, loader = bundle.groups()
    style_size, code_size = int(style_size), int(code_size)
    unpacked = zstandard.ZstdDecompressor().decompress(
        _decode(html.unescape(packed)), max_output_size=style_size + code_size
    )
    wasm_text = re.search(r'const gzWasm="((?:[^"\\]|\\.)*)"', loader)
    if wasm_text is None:
        raise RuntimeError(f"{VISER_CLIENT_HTML} carries no zstd module where this console looks for it")
    wasm = gzip.decompress(_decode(json.loads(f'"{wasm_text.group(1)}"')))
    return {
        "viser.css": ClientAsset(unpacked[:style_size], "text/css; charset=utf-8"),
        "viser.js": ClientAsset(unpacked[style_size:], "text/javascript; charset=utf-8"),
        "zstd.wasm": ClientAsset(wasm, "application/wasm"),
        "loader.js": ClientAsset(LOADER.encode(), "text/javascript; charset=utf-8"),
    }


def _decode(text: str) -> bytes:
    """The bytes of viser's base-88 text: each 5 characters are a big-endian 4-byte group, a tail of r characters
    r - 1 bytes."""
    lookup = np.zeros(128, dtype=np.uint64)
    lookup[np.frombuffer(_ALPHABET.encode(), dtype=np.uint8)] = np.arange(len(_ALPHABET), dtype=np.uint64)
    digits = lookup[np.frombuffer(text.encode("ascii"), dtype=np.uint8)]
    whole = len(digits) // 5 * 5
    groups = digits[:whole].reshape(-1, 5) @ (88 ** np.arange(4, -1, -1, dtype=np.uint64))
    out = groups.astype(">u4").tobytes()
    tail = digits[whole:]
    if len(tail):
        value = 0
        for digit in tail:
            value = value * 88 + int(digit)
        out += value.to_bytes(len(tail) - 1, "big")
    return out
