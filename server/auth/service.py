"""Accounts, passwords (argon2id), cookie sessions with a CSRF token, and login rate limiting.

Roles are ordered: viewer (read) < inspector (review) < lead (sign off, manage flights) < admin (users).
"""

from __future__ import annotations

import hashlib
import secrets
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from enum import IntEnum

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from iiw.server.errors import BadInput, Conflict, DomainError, NotFound
from iiw.server.models import AuthSession, LoginAttempt, User

SESSION_LIFETIME = timedelta(hours=12)
# A name (or a client address) that fails this many times within the window must wait until the window passes.
FAILURES_PER_NAME = 5
FAILURES_PER_CLIENT = 20
RATE_WINDOW = timedelta(minutes=15)
MIN_PASSWORD_LENGTH = 8

_hasher = PasswordHasher()
# Verifying against this when the name is unknown takes as long as a real check, so timing tells nothing.
_DUMMY_HASH = _hasher.hash("not a password anyone has")


class Role(IntEnum):
    viewer = 1
    inspector = 2
    lead = 3
    admin = 4

    @classmethod
    def parse(cls, name: str) -> Role:
        try:
            return cls[name]
        except KeyError:
            raise BadInput(f"no role {name!r} (roles: {', '.join(r.name for r in cls)})") from None


class Unauthenticated(DomainError):
    status = 401


class Forbidden(DomainError):
    status = 403


class TooManyAttempts(DomainError):
    status = 429

    def __init__(self, message: str, *, retry_after_s: int):
        super().__init__(message)
        self.retry_after_s = retry_after_s


@dataclass(frozen=True)
class Principal:
    """Who a request acts for. csrf_token: what unsafe requests must echo in the X-CSRF-Token header."""

    user_id: int
    name: str
    role: Role
    csrf_token: str


@dataclass(frozen=True)
class NewSession:
    token: str  # goes into the cookie only; the database keeps its hash
    csrf_token: str
    expires_at: datetime
    principal: Principal


def _now() -> datetime:
    return datetime.now(UTC)


def _aware(moment: datetime) -> datetime:
    # SQLite hands datetimes back without their zone; they were written in UTC.
    return moment if moment.tzinfo else moment.replace(tzinfo=UTC)


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def add_user(session: Session, *, name: str, role: str, password: str) -> User:
    """A new account; BadInput for a short password or an unknown role, Conflict when the name is taken."""
    name = name.strip()
    if not name or len(name) > 80:
        raise BadInput("a user name must have 1 to 80 characters")
    parsed = Role.parse(role)
    if len(password) < MIN_PASSWORD_LENGTH:
        raise BadInput(f"a password must have at least {MIN_PASSWORD_LENGTH} characters")
    if session.scalar(select(User).where(User.name == name)) is not None:
        raise Conflict(f"a user named {name!r} already exists")
    user = User(name=name, role=parsed.name, password_hash=_hasher.hash(password))
    session.add(user)
    session.flush()
    return user


def list_users(session: Session) -> list[User]:
    return list(session.scalars(select(User).order_by(User.name)))


def set_role(session: Session, *, name: str, role: str) -> User:
    user = session.scalar(select(User).where(User.name == name))
    if user is None:
        raise NotFound(f"no user named {name!r}")
    user.role = Role.parse(role).name
    return user


def _check_rate(session: Session, *, name: str, client: str, now: datetime) -> None:
    since = now - RATE_WINDOW
    for column, value, limit in (
        (LoginAttempt.name, name, FAILURES_PER_NAME),
        (LoginAttempt.client, client, FAILURES_PER_CLIENT),
    ):
        last_success = session.scalar(select(func.max(LoginAttempt.at)).where(column == value, LoginAttempt.succeeded))
        start = max(since, _aware(last_success)) if last_success else since
        failures = list(
            session.scalars(
                select(LoginAttempt.at)
                .where(column == value, ~LoginAttempt.succeeded, LoginAttempt.at > start)
                .order_by(LoginAttempt.at)
            )
        )
        if len(failures) >= limit:
            wait = int((_aware(failures[-limit]) + RATE_WINDOW - now).total_seconds()) + 1
            raise TooManyAttempts(
                f"too many failed sign-ins; try again in {max(wait, 1)} s", retry_after_s=max(wait, 1)
            )


def sign_in(session: Session, *, name: str, password: str, client: str) -> NewSession:
    """Check the password and open a session; every try is recorded for rate limiting.

    Unauthenticated for a wrong name or password (the same message for both), TooManyAttempts when the name or the
    client has failed too often lately. The caller commits (also on failure, so that the failure is counted)."""
    now = _now()
    _check_rate(session, name=name, client=client, now=now)
    user = session.scalar(select(User).where(User.name == name))
    try:
        _hasher.verify(user.password_hash if user else _DUMMY_HASH, password)
        ok = user is not None
    except (VerificationError, InvalidHashError):
        ok = False
    session.add(LoginAttempt(name=name[:80], client=client[:80], succeeded=ok, at=now))
    if not ok:
        session.flush()
        raise Unauthenticated("wrong user name or password")
    if _hasher.check_needs_rehash(user.password_hash):
        user.password_hash = _hasher.hash(password)
    token, csrf = secrets.token_urlsafe(32), secrets.token_urlsafe(32)
    expires = now + SESSION_LIFETIME
    session.add(
        AuthSession(token_hash=hash_token(token), user_id=user.id, csrf_token=csrf, created_at=now, expires_at=expires)
    )
    session.execute(delete(AuthSession).where(AuthSession.user_id == user.id, AuthSession.expires_at < now))
    session.flush()
    return NewSession(token, csrf, expires, Principal(user.id, user.name, Role[user.role], csrf))


def resolve(session: Session, token: str | None) -> Principal | None:
    """The principal of a live session token; None for no, an unknown or an expired token."""
    if not token:
        return None
    row = session.get(AuthSession, hash_token(token))
    if row is None or _aware(row.expires_at) <= _now():
        return None
    return Principal(row.user.id, row.user.name, Role[row.user.role], row.csrf_token)


def sign_out(session: Session, token: str | None) -> None:
    if token:
        session.execute(delete(AuthSession).where(AuthSession.token_hash == hash_token(token)))
