"""Helpers shared by the server and browser tests: an API client, the real app under uvicorn, and Debian's chromium.

Every test that talks to the app goes through `api_client` or `LiveServer`, so the way a test signs in lives here only.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from iiw.server.config import Settings
from iiw.server.main import create_app

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]

browser_tests = [
    pytest.mark.browser,
    pytest.mark.slow,
    pytest.mark.skipif(not CHROMIUM.exists(), reason=f"Debian's chromium is not installed at {CHROMIUM}"),
]
# The controls that change something: none is shown to a viewer.
WRITE_CONTROLS = (
    "#review-dispositions",
    "#review-severities",
    "#review-notes",
    "#review-save-notes",
    "#second-opinion-run",
    "#filter-save",
    "#filter-process",
    "#signoff",
    "#signoff-pending",
)

# The three screens issue 18's inspector used: new_page(**BROWSER_SIZES[size]); the tablet is driven by touch.
BROWSER_SIZES = {
    "1600x1000": {"viewport": {"width": 1600, "height": 1000}},
    "1280x720": {"viewport": {"width": 1280, "height": 720}},
    "1024x768-touch": {"viewport": {"width": 1024, "height": 768}, "has_touch": True},
}


TEST_PASSWORD = "correct horse battery staple"


def ingest_into(settings: Settings, recording: Path, **ingest_options) -> int:
    """Ingest the recording at `recording` into the (migrated) database of `settings`; the new flight's id."""
    from iiw.pipelines.recordings import open_recording
    from iiw.server.db import make_engine, session_factory
    from iiw.server.flights.ingest import ingest_recording

    engine = make_engine(settings.resolved_database_url)
    try:
        return ingest_recording(
            session_factory(engine), recording=open_recording(recording), data_dir=settings.data_dir, **ingest_options
        )
    finally:
        engine.dispose()


def account_name(role: str) -> str:
    """The name of the test account with `role` (test-admin, test-viewer, ...)."""
    return f"test-{role}"


def ensure_user(app, *, name: str, role: str, password: str = TEST_PASSWORD) -> None:
    """Create the account `name` in the started app's database unless it exists."""
    from sqlalchemy import select

    from iiw.server.auth.service import add_user
    from iiw.server.db import transaction
    from iiw.server.models import User

    with transaction(app.state.session_factory) as session:
        if session.scalar(select(User).where(User.name == name)) is None:
            add_user(session, name=name, role=role, password=password)


def sign_in_client(client, *, role: str = "admin") -> dict:
    """Sign `client` (a TestClient or httpx.Client) in as the test account with `role`, creating it if needed; it
    then sends the session cookie and the CSRF header on every request. Returns the login response body."""
    ensure_user(client.app if hasattr(client, "app") else client.iiw_app, name=account_name(role), role=role)
    client.cookies.clear()
    response = client.post("/api/auth/login", json={"name": account_name(role), "password": TEST_PASSWORD})
    assert response.status_code == 200, response.text
    body = response.json()
    client.headers["X-CSRF-Token"] = body["csrf_token"]
    return body


@contextmanager
def api_client(settings: Settings, *, role: str | None = "admin") -> Iterator[TestClient]:
    """A TestClient on the real app built from `settings`, signed in as the test account with `role` (created in
    the settings' database when missing; default admin). role=None: not signed in."""
    with TestClient(create_app(settings)) as client:
        if role is not None:
            sign_in_client(client, role=role)
        yield client


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class LiveServer:
    """The real app under uvicorn in a background thread.

    While one runs, pages from `launched_chromium()`'s browser start signed in as its test admin (pass
    role="viewer" etc. to new_page / new_context for another role, role=None for none); `http(role)` is an
    httpx client signed in the same way.
    """

    current: LiveServer | None = None

    def __init__(self, settings: Settings):
        import uvicorn

        self.app = create_app(settings)
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        config = uvicorn.Config(
            self.app,
            host="127.0.0.1",
            port=self.port,
            log_level="warning",
            timeout_keep_alive=settings.keep_alive_s,  # as `iiw serve` runs it
        )
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self) -> LiveServer:
        self.thread.start()
        deadline = time.monotonic() + 20
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError("the console did not start")
            time.sleep(0.05)
        self._sessions: dict[str, dict] = {}
        LiveServer.current = self
        return self

    def __exit__(self, *_) -> None:
        if LiveServer.current is self:
            LiveServer.current = None
        self.server.should_exit = True
        self.thread.join(timeout=20)

    @contextmanager
    def http(self, role: str | None = "admin") -> Iterator:
        """`with live.http("viewer") as client:` an httpx.Client on this server, signed in as the test account
        with `role` (None: not signed in)."""
        import httpx

        with httpx.Client(base_url=self.url, timeout=60) as client:
            client.iiw_app = self.app
            if role is not None:
                sign_in_client(client, role=role)
            yield client

    def session_cookies(self, role: str) -> list[dict]:
        """Cookies of a signed-in session for `role`, for a browser context (one session per role and server)."""
        if role not in self._sessions:
            with self.http(role) as client:
                self._sessions[role] = dict(client.cookies)
        return [{"name": name, "value": value, "url": self.url} for name, value in self._sessions[role].items()]


def sign_in_page(page, base_url: str, *, name: str, password: str = TEST_PASSWORD) -> None:
    """Sign in through the console's own login form, as a person would; waits for the flight list."""
    page.goto(f"{base_url}/login")
    page.fill("#login-name", name)
    page.fill("#login-password", password)
    page.click("#login-submit")
    page.wait_for_url(f"{base_url}/")


class _SigningBrowser:
    """A Playwright browser whose new pages carry the running LiveServer's session (see LiveServer)."""

    def __init__(self, browser):
        self._browser = browser

    def __getattr__(self, name):
        return getattr(self._browser, name)

    def new_context(self, *, role: str | None = "admin", **options):
        context = self._browser.new_context(**options)
        if role is not None and LiveServer.current is not None:
            context.add_cookies(LiveServer.current.session_cookies(role))
        return context

    def new_page(self, *, role: str | None = "admin", **options):
        context = self.new_context(role=role, **options)
        return context.new_page()  # the context goes with the browser


@contextmanager
def launched_chromium() -> Iterator:
    """Debian's headless chromium driven by Playwright (never a downloaded browser); its new pages are signed in
    to the running LiveServer (see LiveServer)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            yield _SigningBrowser(browser)
        finally:
            browser.close()


def wait_for(condition, *, timeout_s: float, what: str):
    """Poll `condition` until it returns something truthy; fail naming `what` after `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def console_answers(base_url: str) -> bool:
    """Whether a console at `base_url` answers its health check (pausing briefly when it does not, for polling)."""
    import httpx

    try:
        return httpx.get(base_url + "/api/health", timeout=2).status_code == 200
    except httpx.HTTPError:
        time.sleep(0.2)
        return False
