"""`iiw serve` keeps idle HTTP connections open for IIW_KEEP_ALIVE_S, not uvicorn's 5 s.

A pooled client (httpx keeps idle connections 5 s, nginx 60 s) that reuses a connection at the moment the server
closes it gets a 'connection reset by peer' instead of an answer; the console must be the side that waits longer.
"""

from __future__ import annotations

import socket
import time

import pytest

from benchmarks.console_process import serve
from iiw.server.db import upgrade
from tests.support import free_port

HEALTH = b"GET /api/health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"


def _ask(connection: socket.socket) -> bytes:
    """Send a health check on an open connection and read its whole answer (b"" if the server had closed it)."""
    connection.sendall(HEALTH)
    answer = b""
    while b"\r\n\r\n" not in answer:
        chunk = connection.recv(4096)
        if not chunk:
            return answer
        answer += chunk
    head, body = answer.split(b"\r\n\r\n", 1)
    length = next(int(line.split(b":")[1]) for line in head.lower().splitlines() if line.startswith(b"content-length"))
    while len(body) < length:
        body += connection.recv(4096)
    return answer


@pytest.mark.slow
def test_an_idle_connection_outlives_uvicorns_default_and_closes_after_the_setting(tmp_path):
    keep_alive_s = 8
    port = free_port()
    database_url = f"sqlite:///{tmp_path / 'iiw.sqlite3'}"
    upgrade(database_url)
    server = serve(
        tmp_path, database_url, port, viser_port=free_port(), settings={"IIW_KEEP_ALIVE_S": str(keep_alive_s)}
    )
    try:
        reused, left_idle = (socket.create_connection(("127.0.0.1", port), timeout=10) for _ in range(2))
        with reused, left_idle:
            assert _ask(reused).startswith(b"HTTP/1.1 200")
            assert _ask(left_idle).startswith(b"HTTP/1.1 200")
            time.sleep(6.5)  # past uvicorn's own 5 s and httpx's 5 s pool
            assert _ask(reused).startswith(b"HTTP/1.1 200"), "the connection was closed before IIW_KEEP_ALIVE_S"
            time.sleep(keep_alive_s + 2 - 6.5)
            assert left_idle.recv(1) == b"", "the console closes a connection idle longer than IIW_KEEP_ALIVE_S"
    finally:
        server.terminate()
        server.wait(timeout=60)
