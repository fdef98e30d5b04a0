"""What every request meets first: a body size limit and the security headers of every answer.

Both are plain ASGI middlewares (server.main installs them), so they also cover the static files, the 3D scene's
assets and errors raised before a route runs.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sized

from starlette.exceptions import HTTPException
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from iiw.server.errors import BadInput

# The console's pages load only their own scripts and styles, talk only to their own origin and are never framed.
PAGE_POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; connect-src 'self'; "
    "object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
)
# FastAPI's /docs and /redoc pages load Swagger UI or ReDoc from their CDN, with a short inline start-up script.
DOCS_POLICY = (
    "default-src 'self'; script-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net; "
    "style-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net https://fonts.googleapis.com; "
    "font-src https://fonts.gstatic.com; img-src 'self' data: https://fastapi.tiangolo.com; connect-src 'self'; "
    "worker-src blob:; object-src 'none'; base-uri 'none'; frame-ancestors 'none'"
)
DOCS_PATHS = ("/docs", "/redoc")


class BodyTooLarge(HTTPException):
    def __init__(self, limit: int, setting: str):
        super().__init__(413, f"the request body is over the limit of {limit} bytes ({setting})")


class BodyLimit:
    """Refuse (413) a request whose body is over its limit: at once when Content-Length says so, else as soon as
    the bytes received pass it, before the app has read (or parsed) more. `limit_for(path)` gives the limit and the
    setting that names it, so that uploads get theirs."""

    def __init__(self, app: ASGIApp, *, limit_for: Callable[[str], tuple[int, str]]):
        self.app = app
        self.limit_for = limit_for

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit, setting = self.limit_for(scope["path"])
        declared = dict(scope["headers"]).get(b"content-length", b"").decode("latin-1")
        if declared.isdigit() and int(declared) > limit:
            await JSONResponse({"detail": BodyTooLarge(limit, setting).detail}, 413)(scope, receive, send)
            return
        received = 0

        async def counted() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    # An HTTPException, so that FastAPI's body parsing and the routes pass it on as a 413.
                    raise BodyTooLarge(limit, setting)
            return message

        await self.app(scope, counted, send)


class SecurityHeaders:
    """Add nosniff, a referrer policy and a Content-Security-Policy to every HTTP answer. A route that sets its own
    Content-Security-Policy (the 3D scene page) keeps it."""

    def __init__(self, app: ASGIApp):
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        policy = DOCS_POLICY if scope["path"] in DOCS_PATHS else PAGE_POLICY

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                present = {name.lower() for name, _ in headers}
                for name, value in (
                    (b"x-content-type-options", b"nosniff"),
                    (b"referrer-policy", b"same-origin"),
                    (b"content-security-policy", policy.encode()),
                    (b"x-frame-options", b"DENY"),
                ):
                    if name not in present and not (
                        name == b"x-frame-options" and b"content-security-policy" in present
                    ):
                        headers.append((name, value))
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, with_headers)


class MessageRate:
    """A token bucket: on average `per_s` messages a second, bursts of up to `burst_s` seconds' worth."""

    def __init__(self, per_s: float, *, burst_s: float = 2.0):
        self.per_s = per_s
        self.capacity = per_s * burst_s
        self._tokens = self.capacity
        self._at = time.monotonic()

    def allow(self) -> bool:
        """Count one message; False when it is over the rate (and then it is not counted)."""
        now = time.monotonic()
        self._tokens = min(self.capacity, self._tokens + (now - self._at) * self.per_s)
        self._at = now
        if self._tokens < 1.0:
            return False
        self._tokens -= 1.0
        return True


def check_chain_length(steps: Sized, *, max_steps: int) -> None:
    """BadInput for a filter chain longer than `max_steps` (IIW_MAX_CHAIN_STEPS): every step runs on every frame."""
    if len(steps) > max_steps:
        raise BadInput(f"a filter chain has at most {max_steps} steps (IIW_MAX_CHAIN_STEPS); this one has {len(steps)}")
