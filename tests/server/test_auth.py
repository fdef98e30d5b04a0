"""Accounts and access: every API route but login and health needs a session, roles are enforced on the server,
unsafe methods need the CSRF token, sign-in is rate limited and no password reaches a log."""

from __future__ import annotations

import logging
from datetime import timedelta

import pytest
from fastapi.routing import APIRoute, APIWebSocketRoute, iter_route_contexts
from sqlalchemy import select, update
from starlette.websockets import WebSocketDisconnect

from iiw.server.auth.access import SAFE_METHODS, required_role
from iiw.server.auth.service import Role
from iiw.server.cli import main as iiw
from iiw.server.config import get_settings
from iiw.server.db import make_engine, session_factory
from iiw.server.models import AuthSession, LoginThrottle, User, utcnow
from tests.support import TEST_PASSWORD, account_name, api_client, ensure_user, sign_in_client

PUBLIC_API = {("/api/auth/login", "POST"), ("/api/health", "GET")}


def api_operations(app) -> list[tuple[str, str, object]]:
    """(path, method, endpoint) of every HTTP route of the app, plus the scene's WebSocket as method 'WS'."""
    found = []
    for context in iter_route_contexts(app.routes):
        route = context.route
        if isinstance(route, APIRoute):
            found += [(route.path, method, route.endpoint) for method in sorted(route.methods)]
        elif isinstance(route, APIWebSocketRoute):
            found.append((route.path, "WS", route.endpoint))
    return found


def concrete(path: str) -> str:
    return (
        path.replace("{flight_id}", "1")
        .replace("{finding_id}", "1")
        .replace("{index}", "0")
        .replace("{position}", "0")
        .replace("{detection_id}", "1")
        .replace("{opinion_id}", "1")
        .replace("{verdict_id}", "1")
        .replace("{run}", "1")
        .replace("{number}", "1")
    )


@pytest.fixture
def anonymous(migrated_settings):
    with api_client(migrated_settings, role=None) as client:
        yield client


def test_every_api_route_but_login_and_health_needs_a_session(anonymous):
    operations = api_operations(anonymous.app)
    api = [(p, m, e) for p, m, e in operations if p.startswith(("/api/", "/scene/"))]
    assert len(api) > 25 and {(p, m) for p, m, _ in api} >= PUBLIC_API
    checked = 0
    for path, method, endpoint in api:
        if (path, method) in PUBLIC_API:
            assert required_role(endpoint, method) is None
            continue
        if method == "WS":
            with pytest.raises(WebSocketDisconnect) as closed:
                with anonymous.websocket_connect(concrete(path)) as socket:
                    socket.receive_bytes()
            assert closed.value.code == 4401
        else:
            response = anonymous.request(method, concrete(path), json={})
            assert response.status_code == 401, (method, path, response.text)
            assert "sign in" in response.json()["detail"]
        checked += 1
    assert checked == len(api) - len(PUBLIC_API)
    assert anonymous.get("/api/health").status_code == 200


def test_a_viewers_writes_are_refused_with_403(migrated_settings):
    with api_client(migrated_settings, role="viewer") as viewer:
        writes = [
            (p, m, e)
            for p, m, e in api_operations(viewer.app)
            if p.startswith("/api/") and m not in SAFE_METHODS | {"WS"} and (p, m) not in PUBLIC_API
        ]
        refused = {(p, m): required_role(e, m) for p, m, e in writes if required_role(e, m) > Role.viewer}
        assert ("/api/findings/{finding_id}/review", "PATCH") in refused
        assert ("/api/flights/{flight_id}/signoffs", "POST") in refused and ("/api/users", "POST") in refused
        for (path, method), needed in refused.items():
            response = viewer.request(method, concrete(path), json={})
            assert response.status_code == 403, (method, path, response.text)
            assert response.json()["detail"] == (
                f"{account_name('viewer')} has the viewer role; this needs the {needed.name} role or above"
            )
        assert viewer.get("/api/flights").status_code == 200
        assert viewer.get("/api/auth/me").json()["role"] == "viewer"


def test_roles_are_ordered_and_checked_per_route(migrated_settings):
    with api_client(migrated_settings, role="lead") as lead:
        assert lead.get("/api/users").status_code == 403  # admins only
        assert lead.post("/api/users", json={"name": "x", "role": "viewer", "password": "y" * 8}).status_code == 403
    with api_client(migrated_settings, role="admin") as admin:
        made = admin.post("/api/users", json={"name": "ines", "role": "inspector", "password": "long enough, surely"})
        assert made.status_code == 201 and made.json()["role"] == "inspector"
        assert "password" not in made.text and "argon2" not in made.text
        assert {u["name"]: u["role"] for u in admin.get("/api/users").json()}["ines"] == "inspector"
        assert (
            admin.post(
                "/api/users", json={"name": "ines", "role": "viewer", "password": "long enough, surely"}
            ).status_code
            == 409
        )


def test_unsafe_methods_need_the_csrf_token(migrated_settings):
    with api_client(migrated_settings, role="admin") as client:
        body = {"name": "carol", "role": "viewer", "password": "long enough, surely"}
        token = client.headers.pop("X-CSRF-Token")
        missing = client.post("/api/users", json=body)
        assert missing.status_code == 403 and "X-CSRF-Token" in missing.json()["detail"]
        assert client.post("/api/users", json=body, headers={"X-CSRF-Token": token[::-1]}).status_code == 403
        assert client.post("/api/users", json=body, headers={"X-CSRF-Token": token}).status_code == 201


def test_passwords_are_argon2_hashed_and_never_logged(migrated_settings, caplog):
    caplog.set_level(logging.DEBUG)
    with api_client(migrated_settings, role=None) as client:
        ensure_user(client.app, name="dora", role="inspector", password="dora's secret words")
        assert client.post("/api/auth/login", json={"name": "dora", "password": "wrong words"}).status_code == 401
        assert (
            client.post("/api/auth/login", json={"name": "dora", "password": "dora's secret words"}).status_code == 200
        )
        with client.app.state.session_factory() as session:
            stored = session.scalar(select(User).where(User.name == "dora"))
            assert stored.password_hash.startswith("$argon2id$") and "secret" not in stored.password_hash
            assert "secret" not in repr(stored)
            token_hashes = session.scalars(select(AuthSession.token_hash)).all()
    assert client.cookies.get("iiw_session") not in token_hashes  # only the token's hash is stored
    logged = "\n".join(record.getMessage() for record in caplog.records)
    assert "secret words" not in logged and "wrong words" not in logged


def test_sign_in_is_rate_limited_per_name(migrated_settings):
    with api_client(migrated_settings, role=None) as client:
        ensure_user(client.app, name="erin", role="viewer")
        for _ in range(migrated_settings.login_free_failures):
            assert client.post("/api/auth/login", json={"name": "erin", "password": "guess"}).status_code == 401
        blocked = client.post("/api/auth/login", json={"name": "erin", "password": TEST_PASSWORD})
        assert blocked.status_code == 429 and int(blocked.headers["Retry-After"]) > 0
        ensure_user(client.app, name="fred", role="viewer")  # another name is not blocked
        assert client.post("/api/auth/login", json={"name": "fred", "password": TEST_PASSWORD}).status_code == 200
        with client.app.state.session_factory.kw["bind"].begin() as connection:  # the wait passes
            connection.execute(update(LoginThrottle).values(next_try_at=utcnow() - timedelta(seconds=1)))
        assert client.post("/api/auth/login", json={"name": "erin", "password": TEST_PASSWORD}).status_code == 200


def test_sign_out_and_expiry_end_the_session(migrated_settings):
    with api_client(migrated_settings, role="inspector") as client:
        assert client.get("/api/auth/me").json()["name"] == account_name("inspector")
        assert client.post("/api/auth/logout").status_code == 204
        assert client.get("/api/auth/me").status_code == 401
        sign_in_client(client, role="inspector")
        with client.app.state.session_factory.kw["bind"].begin() as connection:
            connection.execute(update(AuthSession).values(expires_at=utcnow() - timedelta(seconds=1)))
        assert client.get("/api/flights").status_code == 401


def test_cli_adds_users_and_refuses_bad_ones(migrated_settings, monkeypatch, capsys):
    monkeypatch.setenv("IIW_DATABASE_URL", migrated_settings.database_url)
    monkeypatch.setenv("IIW_DATA_DIR", str(migrated_settings.data_dir))
    get_settings.cache_clear()
    try:
        assert iiw(["user", "add", "gina", "--role", "lead", "--password", "gina's long pass"]) == 0
        assert iiw(["user", "add", "gina", "--role", "viewer", "--password", "another long one"]) == 2
        assert iiw(["user", "add", "hal", "--role", "viewer", "--password", "short"]) == 2
        errors = capsys.readouterr().err
        assert "already exists" in errors and "at least 12" in errors and "Traceback" not in errors
    finally:
        get_settings.cache_clear()
    engine = make_engine(migrated_settings.database_url)
    with session_factory(engine)() as session:
        assert {u.name: u.role for u in session.scalars(select(User))} == {"gina": "lead"}
    engine.dispose()
    with api_client(migrated_settings, role=None) as client:
        assert (
            client.post("/api/auth/login", json={"name": "gina", "password": "gina's long pass"}).json()["role"]
            == "lead"
        )


@pytest.mark.parametrize(("host", "secure"), [("127.0.0.1", False), ("0.0.0.0", True)])
def test_session_cookies_are_secure_unless_the_console_listens_on_loopback(migrated_settings, host, secure):
    settings = migrated_settings.model_copy(update={"host": host})
    with api_client(settings, role=None) as client:
        ensure_user(client.app, name="hana", role="viewer")
        response = client.post("/api/auth/login", json={"name": "hana", "password": TEST_PASSWORD})
    cookies = response.headers.get_list("set-cookie")
    assert len(cookies) == 2
    assert [("; secure" in cookie.lower()) for cookie in cookies] == [secure, secure]
