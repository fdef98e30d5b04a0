"""The one access check, applied to every route of the app (server.main): a session for all but public routes,
the role each route needs, and the CSRF token on unsafe methods.

A route is public with `@public`; it needs more than the default role with `@requires(Role.lead)`. Without either,
reading needs a viewer and writing (POST, PUT, PATCH, DELETE) an inspector.
"""

from __future__ import annotations

import secrets
from collections.abc import Callable
from typing import Annotated, TypeVar
from urllib.parse import urlsplit

from fastapi import Depends, WebSocketException
from starlette.requests import HTTPConnection

from iiw.server.auth.service import Forbidden, Principal, Role, Unauthenticated, resolve

SESSION_COOKIE = "iiw_session"
CSRF_COOKIE = "iiw_csrf"
CSRF_HEADER = "X-CSRF-Token"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
_ACCESS = "_iiw_access"

Endpoint = TypeVar("Endpoint", bound=Callable)


def public(endpoint: Endpoint) -> Endpoint:
    """Mark a route as open to anyone (login, health, the static pages)."""
    setattr(endpoint, _ACCESS, None)
    return endpoint


def requires(role: Role) -> Callable[[Endpoint], Endpoint]:
    """Mark a route as needing at least `role`, whatever its method."""

    def mark(endpoint: Endpoint) -> Endpoint:
        setattr(endpoint, _ACCESS, role)
        return endpoint

    return mark


def required_role(endpoint: Callable, method: str) -> Role | None:
    """The least role a call of `endpoint` with `method` needs; None for a public route."""
    if hasattr(endpoint, _ACCESS):
        return getattr(endpoint, _ACCESS)
    return Role.viewer if method in SAFE_METHODS else Role.inspector


def authorize(connection: HTTPConnection) -> Principal | None:
    """Who the request acts for, after checking it may: 401 without a live session, 403 for too low a role or a
    missing or wrong CSRF token on an unsafe method. Public routes get the principal when there is one."""
    websocket = connection.scope["type"] == "websocket"
    if websocket and not same_origin(connection):
        # A page on another site may open a WebSocket with the user's cookies: browsers send its Origin.
        raise WebSocketException(code=4403, reason="refused: the WebSocket was opened by a page of another site")
    method = "GET" if websocket else connection.scope["method"]
    route = connection.scope.get("route")
    needed = required_role(route.endpoint, method) if route is not None else Role.viewer
    with connection.app.state.session_factory() as session:
        principal = resolve(session, connection.cookies.get(SESSION_COOKIE))
    if needed is None:
        return principal
    try:
        if principal is None:
            raise Unauthenticated("sign in first: this needs a session (POST /api/auth/login)")
        if principal.role < needed:
            raise Forbidden(
                f"{principal.name} has the {principal.role.name} role; this needs the {needed.name} role or above"
            )
        if method not in SAFE_METHODS:
            sent = connection.headers.get(CSRF_HEADER, "")
            if not secrets.compare_digest(sent.encode(), principal.csrf_token.encode()):
                raise Forbidden(f"missing or wrong {CSRF_HEADER} header (the value of the {CSRF_COOKIE} cookie)")
    except (Unauthenticated, Forbidden) as error:
        if websocket:
            raise WebSocketException(code=4000 + error.status, reason=str(error)[:120]) from None
        raise
    return principal


def same_origin(connection: HTTPConnection) -> bool:
    """Whether the request comes from one of this console's own pages, or from no page at all (no Origin header:
    a program such as a vehicle's client, which carries no one's cookies by accident)."""
    origin = connection.headers.get("origin")
    if origin is None:
        return True
    parts = urlsplit(origin)
    return parts.scheme in ("http", "https") and parts.netloc.lower() == connection.headers.get("host", "").lower()


def current_principal(principal: Annotated[Principal | None, Depends(authorize)]) -> Principal:
    """The signed-in principal, for routes that record who acted (never None on a non-public route)."""
    if principal is None:
        raise Unauthenticated("sign in first: this needs a session (POST /api/auth/login)")
    return principal


PrincipalDep = Annotated[Principal, Depends(current_principal)]
