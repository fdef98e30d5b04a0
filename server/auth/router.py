"""Sign in and out, who am I, and (admins) the user list."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request, Response
from fastapi.responses import JSONResponse

from iiw.server.api import SettingsDep
from iiw.server.auth.access import CSRF_COOKIE, SESSION_COOKIE, PrincipalDep, public, requires
from iiw.server.auth.schemas import LoginIn, MeOut, UserIn, UserOut
from iiw.server.auth.service import Role, Unauthenticated, add_user, list_users, sign_in, sign_out
from iiw.server.auth.throttle import Backoff, TooManyAttempts
from iiw.server.db import transaction

router = APIRouter(prefix="/api", tags=["accounts"])
UNAUTHORISED: dict[int | str, dict[str, Any]] = {
    401: {"description": "Wrong user name or password"},
    429: {"description": "Too many failed tries"},
}


@router.post("/auth/login", response_model=MeOut, responses=UNAUTHORISED, summary="Sign in; sets the session cookie")
@public
def login(body: LoginIn, request: Request, response: Response, settings: SettingsDep) -> MeOut | JSONResponse:
    client = request.client.host if request.client else "unknown"
    failure: Unauthenticated | TooManyAttempts | None = None
    with transaction(request.app.state.session_factory) as session:
        try:
            opened = sign_in(
                session,
                name=body.name,
                password=body.password.get_secret_value(),
                client=client,
                backoff=Backoff(free=settings.login_free_failures, max_delay_s=settings.login_max_delay_s),
            )
        except (Unauthenticated, TooManyAttempts) as error:
            failure = error  # raised after the commit, so that the failed try is counted
    if isinstance(failure, TooManyAttempts):
        return JSONResponse({"detail": str(failure)}, 429, headers={"Retry-After": str(failure.retry_after_s)})
    if failure is not None:
        raise failure
    # Browser-session cookies: the session row carries the expiry, so a stolen old cookie is worth nothing.
    response.set_cookie(
        SESSION_COOKIE, opened.token, httponly=True, samesite="strict", secure=settings.cookies_secure, path="/"
    )
    response.set_cookie(
        CSRF_COOKIE, opened.csrf_token, httponly=False, samesite="strict", secure=settings.cookies_secure, path="/"
    )
    principal = opened.principal
    return MeOut(name=principal.name, role=principal.role.name, csrf_token=principal.csrf_token)


@router.post("/auth/logout", status_code=204, summary="Sign out; ends the session")
@requires(Role.viewer)
def logout(request: Request, response: Response, _: PrincipalDep) -> None:
    with transaction(request.app.state.session_factory) as session:
        sign_out(session, request.cookies.get(SESSION_COOKIE))
    response.delete_cookie(SESSION_COOKIE, path="/")
    response.delete_cookie(CSRF_COOKIE, path="/")


@router.get("/auth/me", response_model=MeOut, summary="Who is signed in")
def me(principal: PrincipalDep) -> MeOut:
    return MeOut(name=principal.name, role=principal.role.name, csrf_token=principal.csrf_token)


@router.get("/users", response_model=list[UserOut], summary="Every account (admins)")
@requires(Role.admin)
def users(request: Request) -> list[UserOut]:
    with request.app.state.session_factory() as session:
        return [UserOut(name=u.name, role=u.role, created_at=u.created_at) for u in list_users(session)]


@router.post("/users", response_model=UserOut, status_code=201, summary="Add an account (admins)")
@requires(Role.admin)
def create_user(body: UserIn, request: Request) -> UserOut:
    with transaction(request.app.state.session_factory) as session:
        user = add_user(session, name=body.name, role=body.role, password=body.password.get_secret_value())
        return UserOut(name=user.name, role=user.role, created_at=user.created_at)
