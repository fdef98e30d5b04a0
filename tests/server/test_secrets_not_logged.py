"""Secrets never reach the logs: a real `iiw serve` process (its uvicorn and application logs, stdout and stderr)
and the CLI, driven through sign-in, failed sign-in, API use, sign-out and errors, on SQLite and PostgreSQL (with a
password in the database URL). None of the passwords, session tokens, CSRF tokens or the database password appear."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from sqlalchemy.engine import make_url

from tests.support import console_answers, free_port, wait_for

ROOT = Path(__file__).resolve().parents[2]
PASSWORD = "Sesame-open-7391-password"
WRONG_PASSWORD = "Wrong-guess-5512-password"
DATABASE_PASSWORD = "Db-secret-2208-password"


@pytest.mark.slow
def test_no_secret_appears_in_any_log(migrated_settings, tmp_path):
    url = migrated_settings.resolved_database_url
    if not url.startswith("sqlite"):
        # The test server trusts local clients, so any password connects; it must still never be printed.
        url = make_url(url).set(password=DATABASE_PASSWORD).render_as_string(hide_password=False)
    env = {k: v for k, v in os.environ.items() if not k.startswith("IIW_")}
    env.update(IIW_DATA_DIR=str(migrated_settings.data_dir), IIW_DATABASE_URL=url, PYTHONUNBUFFERED="1")

    def cli(*args: str) -> str:
        done = subprocess.run(
            [sys.executable, "-m", "iiw.server.cli", *args],
            env=env,
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert done.returncode == 0, done.stderr
        return done.stdout + done.stderr

    logs = [cli("user", "add", "inspector-ann", "--role", "inspector", "--password", PASSWORD), cli("db", "current")]
    port = free_port()
    server_log = tmp_path / "serve.log"
    with open(server_log, "w") as sink:
        server = subprocess.Popen(
            [sys.executable, "-m", "iiw.server.cli", "serve", "--port", str(port)],
            env=env,
            cwd=ROOT,
            stdout=sink,
            stderr=subprocess.STDOUT,
        )
    try:
        base = f"http://127.0.0.1:{port}"
        wait_for(lambda: console_answers(base), timeout_s=120, what="iiw serve to answer")
        secrets = [DATABASE_PASSWORD, *exercise(base, name="inspector-ann")]
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=60)
    logs.append(server_log.read_text())
    everything = "\n".join(logs)
    assert f"IIW console: http://127.0.0.1:{port}/" in everything, "the server's output was captured"
    leaked = [secret for secret in secrets if secret in everything]
    assert not leaked, f"secrets in the logs: {leaked}\n{everything[-3000:]}"


@pytest.mark.parametrize("database_backend", ["sqlite"], indirect=True)
def test_no_secret_appears_even_in_debug_logs(migrated_settings, caplog):
    """Every logger at DEBUG (uvicorn's access log with full URLs included) while the same requests run."""
    from tests.support import LiveServer, ensure_user

    caplog.set_level(logging.DEBUG)
    live = LiveServer(migrated_settings)
    # uvicorn's own loggers do not propagate to the root logger: listen to them directly, at DEBUG.
    uvicorn_loggers = [logging.getLogger(name) for name in ("uvicorn", "uvicorn.error", "uvicorn.access")]
    for logger in uvicorn_loggers:
        logger.setLevel(logging.DEBUG)
        logger.addHandler(caplog.handler)
    try:
        with live:
            ensure_user(live.app, name="inspector-bob", role="inspector", password=PASSWORD)
            secrets = exercise(live.url, name="inspector-bob")
    finally:
        for logger in uvicorn_loggers:
            logger.removeHandler(caplog.handler)
    # httpx/httpcore are this test's own client, tracing its requests; everything else is the server.
    logged = "\n".join(
        f"{record.name}: {record.getMessage()}"
        for record in caplog.records
        if not record.name.startswith(("httpx", "httpcore"))
    )
    assert "/api/auth/login" in logged, "uvicorn's access log was captured"
    leaked = [secret for secret in secrets if secret in logged]
    assert not leaked, f"secrets in the logs: {leaked}"


def exercise(base: str, *, name: str) -> list[str]:
    """Sign in wrongly and rightly, use the API, hit errors, sign out and reuse the dead token; returns every
    secret that went over the wire."""
    secrets = [PASSWORD, WRONG_PASSWORD]
    with httpx.Client(base_url=base, timeout=60) as client:
        refused = client.post("/api/auth/login", json={"name": name, "password": WRONG_PASSWORD})
        assert refused.status_code == 401
        signed_in = client.post("/api/auth/login", json={"name": name, "password": PASSWORD})
        assert signed_in.status_code == 200, signed_in.text
        session_token = client.cookies.get("iiw_session")
        csrf_token = signed_in.json()["csrf_token"]
        assert session_token and csrf_token
        secrets += [session_token, csrf_token]
        client.headers["X-CSRF-Token"] = csrf_token
        assert client.get("/api/flights").status_code == 200
        assert client.get("/api/findings/999999").status_code == 404
        assert client.post("/api/uploads", content=b"not an archive").status_code == 403  # an inspector
        assert client.post("/api/auth/logout").status_code == 204
        # The dead session's token, sent again, is refused and still not echoed anywhere.
        client.cookies.set("iiw_session", session_token)
        assert client.get("/api/flights").status_code == 401
    return secrets
