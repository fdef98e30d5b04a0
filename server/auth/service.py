"""Accounts, passwords (argon2id), cookie sessions with a CSRF token, and sign-in throttling (server.auth.throttle).

Roles are ordered: viewer (read) < inspector (review) < lead (sign off, manage flights) < admin (users).
"""

from __future__ import annotations

import hashlib
import secrets
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from enum import IntEnum
from typing import cast

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from sqlalchemy import CursorResult, delete, func, select
from sqlalchemy.orm import Session

from iiw.server.auth.passwords import check_password
from iiw.server.auth.throttle import Backoff, claim_try, forget, refund
from iiw.server.errors import BadInput, Conflict, DomainError, NotFound
from iiw.server.models import AuthSession, LoginAttempt, User

SESSION_LIFETIME = timedelta(hours=12)
# One client address may fail this many times more than one account name before it waits: a NAT or a proxy's
# users share it.
CLIENT_ALLOWANCE = 4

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


def find_user(session: Session, name: str) -> User | None:
    """The account named `name`, whatever the case of either."""
    return session.scalar(select(User).where(func.lower(User.name) == name.strip().lower()))


def add_user(session: Session, *, name: str, role: str, password: str) -> User:
    """A new account; BadInput for a weak password (server.auth.passwords) or an unknown role, Conflict when the
    name is taken in any case ("Viewer" beside "viewer")."""
    name = name.strip()
    if not name or len(name) > 80:
        raise BadInput("a user name must have 1 to 80 characters")
    parsed = Role.parse(role)
    check_password(password)
    existing = find_user(session, name)
    if existing is not None:
        raise Conflict(f"a user named {existing.name!r} already exists")
    user = User(name=name, role=parsed.name, password_hash=_hasher.hash(password))
    session.add(user)
    session.flush()
    return user


def list_users(session: Session) -> list[User]:
    return list(session.scalars(select(User).order_by(User.name)))


def _existing_user(session: Session, name: str) -> User:
    user = find_user(session, name)
    if user is None:
        raise NotFound(f"no user named {name!r}")
    return user


def set_role(session: Session, *, name: str, role: str) -> User:
    user = _existing_user(session, name)
    user.role = Role.parse(role).name
    return user


def end_sessions(session: Session, *, name: str) -> int:
    """Sign the account out everywhere; how many sessions ended."""
    user = _existing_user(session, name)
    ended = cast(CursorResult, session.execute(delete(AuthSession).where(AuthSession.user_id == user.id)))
    return ended.rowcount


def set_disabled(session: Session, *, name: str, disabled: bool) -> User:
    """Disable an account (it cannot sign in, and every session of it ends) or enable it again."""
    user = _existing_user(session, name)
    user.disabled_at = _now() if disabled else None
    if disabled:
        session.execute(delete(AuthSession).where(AuthSession.user_id == user.id))
    return user


def sign_in(session: Session, *, name: str, password: str, client: str, backoff: Backoff) -> NewSession:
    """Check the password and open a session; every try is claimed against the name and the client first
    (server.auth.throttle) and recorded in login_attempts.

    Unauthenticated for a wrong name or password or a disabled account (one message for all three),
    TooManyAttempts when the name or the client must wait. The caller commits (also on failure, so that the try
    stays counted)."""
    now = _now()
    claim_try(session, key=f"name:{name.strip().lower()[:100]}", now=now, backoff=backoff)
    client_backoff = Backoff(free=backoff.free * CLIENT_ALLOWANCE, max_delay_s=backoff.max_delay_s)
    client_key = f"client:{client[:100]}"
    client_tries = claim_try(session, key=client_key, now=now, backoff=client_backoff)
    user = find_user(session, name)
    try:
        _hasher.verify(user.password_hash if user else _DUMMY_HASH, password)
        ok = user is not None and user.disabled_at is None
    except (VerificationError, InvalidHashError):
        ok = False
    session.add(LoginAttempt(name=name[:80], client=client[:80], succeeded=ok, at=now))
    if user is None or not ok:
        session.flush()
        raise Unauthenticated("wrong user name or password")
    forget(session, key=f"name:{name.strip().lower()[:100]}", now=now)
    refund(session, key=client_key, claimed=client_tries, now=now)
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
    if row is None or _aware(row.expires_at) <= _now() or row.user.disabled_at is not None:
        return None
    return Principal(row.user.id, row.user.name, Role[row.user.role], row.csrf_token)


def sign_out(session: Session, token: str | None) -> None:
    if token:
        session.execute(delete(AuthSession).where(AuthSession.token_hash == hash_token(token)))
