"""The console as its own `iiw serve` process, for benchmarks whose client must not share the server's GIL."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]


def serve(
    data_dir: Path,
    database_url: str,
    port: int,
    *,
    viser_port: int = 8990,
    settings: dict[str, str] | None = None,
    start_timeout_s: float = 60.0,
) -> subprocess.Popen:
    """Start `iiw serve` on `port` over `database_url` (migrated) and `data_dir`; returns once /api/health answers.
    settings: further IIW_ variables for the console (e.g. {"IIW_LIVE_WORKERS": "2"})."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("IIW_")}
    env.update(
        IIW_DATA_DIR=str(data_dir), IIW_DATABASE_URL=database_url, IIW_PORT=str(port), IIW_VISER_PORT=str(viser_port)
    )
    env.update(settings or {})
    process = subprocess.Popen(
        [sys.executable, "-m", "iiw.server.cli", "serve", "--port", str(port)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + start_timeout_s
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=2).status_code < 500:
                return process
        except httpx.HTTPError:
            time.sleep(0.3)
    process.kill()
    raise RuntimeError(f"the console did not start: {process.stderr.read().decode()[-2000:]}")
