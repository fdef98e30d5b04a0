"""Signing in under attack: throttling that parallel guesses cannot get around and that backs off rather than
bans, forwarded headers believed only from configured proxies, strong passwords, names unique in any case,
disabled accounts and revoked sessions, Secure cookies off loopback."""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from datetime import UTC, datetime, timedelta

import pytest
from sqlalchemy import func, insert, select
from sqlalchemy.exc import IntegrityError

from iiw.server.auth.service import Unauthenticated, add_user, resolve, sign_in
from iiw.server.auth.throttle import Backoff, TooManyAttempts, claim_try, forget
from iiw.server.cli import main as iiw
from iiw.server.config import Settings, get_settings
from iiw.server.db import make_engine, session_factory, transaction
from iiw.server.models import LoginAttempt, LoginThrottle, User
from tests.support import TEST_PASSWORD, LiveServer, api_client, ensure_user


def test_parallel_wrong_guesses_get_no_more_tries_than_the_limit(migrated_settings):
    with LiveServer(migrated_settings) as live:
        ensure_user(live.app, name="ivan", role="viewer")
        with live.http(None) as http:

            def guess(n: int) -> int:
                return http.post("/api/auth/login", json={"name": "ivan", "password": f"guess {n}"}).status_code

            started = time.monotonic()
            with ThreadPoolExecutor(max_workers=15) as pool:
                statuses = list(pool.map(guess, range(30)))
            took_s = time.monotonic() - started
        with live.app.state.session_factory() as session:
            evaluated = session.scalar(
                select(func.count()).select_from(LoginAttempt).where(LoginAttempt.name == "ivan")
            )
    # The free tries at once; then one more after 1 s, another 2 s later, ...: k more need 2**k - 1 seconds.
    limit = migrated_settings.login_free_failures + math.floor(math.log2(took_s + 1))
    assert evaluated <= limit and statuses.count(401) == evaluated and statuses.count(429) == 30 - evaluated


def test_failed_tries_back_off_and_never_ban(migrated_settings):
    backoff = Backoff(free=3, max_delay_s=8.0)
    t0 = datetime(2026, 1, 1, tzinfo=UTC)
    engine = make_engine(migrated_settings.resolved_database_url)
    factory = session_factory(engine)
    waits = []
    now = t0
    for _ in range(3):  # the free tries go at once
        with transaction(factory) as session:
            claim_try(session, key="name:kim", now=now, backoff=backoff)
    for _ in range(6):  # then each waits twice as long as the one before, up to the cap
        with pytest.raises(TooManyAttempts) as refused, transaction(factory) as session:
            claim_try(session, key="name:kim", now=now, backoff=backoff)
        waits.append(refused.value.retry_after_s)
        now += timedelta(seconds=refused.value.retry_after_s)
        with transaction(factory) as session:
            claim_try(session, key="name:kim", now=now, backoff=backoff)
    assert waits == [1, 2, 4, 8, 8, 8]
    with transaction(factory) as session:  # the rightful user signs in: the count starts again
        forget(session, key="name:kim", now=now)
    for _ in range(3):
        with transaction(factory) as session:
            claim_try(session, key="name:kim", now=now, backoff=backoff)
    engine.dispose()


def test_colleagues_behind_one_address_never_use_up_its_tries_but_its_failures_still_count(
    migrated_settings, monkeypatch
):
    backoff = Backoff(free=2, max_delay_s=8.0)  # the address may fail 2 * CLIENT_ALLOWANCE = 8 times at once
    # The clock stands still, so a wait set here never runs out while slow password hashing goes on.
    monkeypatch.setattr("iiw.server.auth.service._now", lambda: datetime(2026, 1, 1, tzinfo=UTC))
    engine = make_engine(migrated_settings.resolved_database_url)
    factory = session_factory(engine)
    with transaction(factory) as session:
        for name in ("ana", "ben"):
            add_user(session, name=name, role="viewer", password=TEST_PASSWORD)

    def attempt(name: str, password: str) -> str:
        with transaction(factory) as session:  # committed on failure too, as the login route does
            try:
                sign_in(session, name=name, password=password, client="10.0.0.1", backoff=backoff)
            except Unauthenticated:
                return "wrong"
            except TooManyAttempts:
                return "wait"
        return "in"

    # Thirty rightful sign-ins, far more than the address's eight free tries: every one gets in.
    assert [attempt(("ana", "ben")[n % 2], TEST_PASSWORD) for n in range(30)] == ["in"] * 30
    # A guesser at the same address who signs in to their own account between guesses gains nothing: the
    # address's ninth failure waits, as it would without the sign-ins.
    outcomes = []
    for n in range(9):
        outcomes.append(attempt(f"nobody{n}", "guess"))
        assert attempt("ben", TEST_PASSWORD) in ("in", "wait")
    assert outcomes == ["wrong"] * 8 + ["wait"]
    engine.dispose()


def test_forwarded_headers_count_only_from_a_trusted_proxy(migrated_settings):
    def throttled_clients(settings: Settings) -> set[str]:
        with api_client(settings, role=None) as client:
            ensure_user(client.app, name="lena", role="viewer")
            for address in ("198.51.100.1", "198.51.100.2"):
                client.post(
                    "/api/auth/login",
                    json={"name": "lena", "password": "wrong guess"},
                    headers={"X-Forwarded-For": address},
                )
            with client.app.state.session_factory() as session:
                keys = session.scalars(select(LoginThrottle.key).where(LoginThrottle.key.like("client:%")))
                return {key.removeprefix("client:") for key in keys}

    assert throttled_clients(migrated_settings) == {"testclient"}  # the socket's peer, whatever the header says
    proxied = migrated_settings.model_copy(update={"trusted_proxies": ["testclient"]})
    assert throttled_clients(proxied) >= {"198.51.100.1", "198.51.100.2"}


@pytest.mark.parametrize(
    ("password", "problem"),
    [
        ("aaaaaaaa", "at least 12"),  # eight identical characters
        ("aaaaaaaaaaaa", "different characters"),
        ("password1234", "common passwords"),
        ("QazWsxEdcRfv", "common passwords"),  # on the list in any case
    ],
)
def test_weak_passwords_are_refused(migrated_settings, password, problem):
    with api_client(migrated_settings) as admin:
        made = admin.post("/api/users", json={"name": "mona", "role": "viewer", "password": password})
        assert made.status_code == 422 and problem in made.json()["detail"]
        good = admin.post("/api/users", json={"name": "mona", "role": "viewer", "password": "mona's own words"})
        assert good.status_code == 201


def test_user_names_are_unique_whatever_their_case(migrated_settings):
    with api_client(migrated_settings) as admin:
        assert admin.post("/api/users", json={"name": "viewer", "role": "viewer", "password": TEST_PASSWORD}).is_success
        twin = admin.post("/api/users", json={"name": "Viewer", "role": "lead", "password": TEST_PASSWORD})
        assert twin.status_code == 409 and "'viewer' already exists" in twin.json()["detail"]
        # The database itself refuses the pair, whatever client writes it.
        with pytest.raises(IntegrityError), transaction(admin.app.state.session_factory) as session:
            session.execute(insert(User).values(name="VIEWER", role="viewer", password_hash="x"))
        # Signing in takes the name in any case.
        signed = admin.post("/api/auth/login", json={"name": "VIEWER", "password": TEST_PASSWORD})
        assert signed.status_code == 200 and signed.json()["name"] == "viewer"


def test_disabling_an_account_ends_its_sessions_and_its_sign_ins(migrated_settings, monkeypatch):
    with api_client(migrated_settings, role="inspector") as client:
        token = client.cookies["iiw_session"]
        assert client.get("/api/auth/me").status_code == 200
        monkeypatch.setenv("IIW_DATABASE_URL", migrated_settings.resolved_database_url)
        monkeypatch.setenv("IIW_DATA_DIR", str(migrated_settings.data_dir))
        get_settings.cache_clear()
        try:
            assert iiw(["user", "disable", "test-inspector"]) == 0
            assert client.get("/api/auth/me").status_code == 401
            with client.app.state.session_factory() as session:
                assert resolve(session, token) is None
            again = client.post("/api/auth/login", json={"name": "test-inspector", "password": TEST_PASSWORD})
            assert again.status_code == 401
            assert iiw(["user", "enable", "test-inspector"]) == 0
            back = client.post("/api/auth/login", json={"name": "test-inspector", "password": TEST_PASSWORD})
            assert back.status_code == 200
            client.headers["X-CSRF-Token"] = back.json()["csrf_token"]
            assert iiw(["user", "sign-out", "test-inspector"]) == 0  # revoked everywhere, account kept
            assert client.get("/api/auth/me").status_code == 401
        finally:
            get_settings.cache_clear()


def test_cookies_are_secure_unless_the_console_is_on_loopback(migrated_settings):
    assert not Settings(host="127.0.0.1").cookies_secure and Settings(host="0.0.0.0").cookies_secure
    assert not Settings(host="0.0.0.0", secure_cookies=False).cookies_secure
    public = migrated_settings.model_copy(update={"host": "0.0.0.0"})
    with api_client(public, role=None) as client:
        ensure_user(client.app, name="nils", role="viewer")
        answer = client.post("/api/auth/login", json={"name": "nils", "password": TEST_PASSWORD})
        cookies = answer.headers.get_list("set-cookie")
        assert len(cookies) == 2 and all("Secure" in cookie for cookie in cookies)
