"""Sign-in throttling that parallel requests cannot get around, and that backs off rather than bans.

Each account name and each client address has a row (models.LoginThrottle): the tries since the last success and
when the next try may be made. A try is claimed before the password is checked, by an UPDATE that only succeeds
while the row still holds the count that was read (compare-and-swap), so two requests can never claim the same
try. The first `free` tries go at once; after that each next try waits twice as long as the one before, up to
`max_delay_s`: the rightful user, who knows the password, is kept waiting minutes at most and is never locked out.
A key left alone for QUIET is forgotten.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import cast

from sqlalchemy import CursorResult, select, update
from sqlalchemy.dialects.postgresql import insert as postgresql_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.orm import Session

from iiw.server.errors import DomainError
from iiw.server.models import LoginThrottle

QUIET = timedelta(minutes=15)
CLAIM_TRIES = 50  # a claim lost to a parallel request is retried on the new count


class TooManyAttempts(DomainError):
    status = 429

    def __init__(self, message: str, *, retry_after_s: int):
        super().__init__(message)
        self.retry_after_s = retry_after_s


@dataclass(frozen=True)
class Backoff:
    """`free` tries at once, then waits of 1, 2, 4 ... seconds, at most `max_delay_s`."""

    free: int
    max_delay_s: float

    def wait_after(self, tries: int) -> timedelta:
        if tries < self.free:
            return timedelta(0)
        return timedelta(seconds=min(2.0 ** (tries - self.free), self.max_delay_s))


def _aware(moment: datetime) -> datetime:
    # SQLite hands datetimes back without their zone; they were written in UTC.
    return moment if moment.tzinfo else moment.replace(tzinfo=UTC)


def claim_try(session: Session, *, key: str, now: datetime, backoff: Backoff) -> int:
    """Count one sign-in try against `key` and return the count it made, or raise TooManyAttempts saying how long
    to wait. The caller commits."""
    for _ in range(CLAIM_TRIES):
        row = session.execute(
            select(LoginThrottle.failures, LoginThrottle.next_try_at).where(LoginThrottle.key == key)
        ).one_or_none()
        if row is None:
            _insert_once(session, key=key, now=now)
            continue
        failures, next_try_at = row[0], _aware(row[1])
        if next_try_at > now:
            wait = max(1, int((next_try_at - now).total_seconds() + 0.999))
            raise TooManyAttempts(f"too many failed sign-ins; try again in {wait} s", retry_after_s=wait)
        tries = 1 if now - next_try_at > QUIET else failures + 1
        # An UPDATE's result is a CursorResult (it has the row count); Session.execute is typed for any statement.
        claimed = cast(
            CursorResult,
            session.execute(
                update(LoginThrottle)
                .where(LoginThrottle.key == key, LoginThrottle.failures == failures)
                .values(failures=tries, next_try_at=now + backoff.wait_after(tries))
                .execution_options(synchronize_session=False)
            ),
        )
        if claimed.rowcount == 1:
            return tries
    raise TooManyAttempts("too many sign-ins at once; try again in 1 s", retry_after_s=1)


def forget(session: Session, *, key: str, now: datetime) -> None:
    """A successful sign-in: the key's failed tries no longer count."""
    session.execute(
        update(LoginThrottle)
        .where(LoginThrottle.key == key)
        .values(failures=0, next_try_at=now)
        .execution_options(synchronize_session=False)
    )


def refund(session: Session, *, key: str, claimed: int, now: datetime) -> None:
    """A successful sign-in gives back the try it claimed against `key` (claim_try made the count `claimed`).

    Used for client addresses: colleagues behind one NAT who sign in rightly never use up the address's tries,
    while failed tries from it stay counted, so signing in to one's own account cannot clear a guesser's count.
    When no other try came in meanwhile, the wait this claim set goes too (the claim only succeeded because the
    key's earlier wait had passed); otherwise only the count is given back.
    """
    session.execute(
        update(LoginThrottle)
        .where(LoginThrottle.key == key, LoginThrottle.failures == claimed)
        .values(failures=claimed - 1, next_try_at=now)
        .execution_options(synchronize_session=False)
    )
    session.execute(
        update(LoginThrottle)
        .where(LoginThrottle.key == key, LoginThrottle.failures > claimed)
        .values(failures=LoginThrottle.failures - 1)
        .execution_options(synchronize_session=False)
    )


def _insert_once(session: Session, *, key: str, now: datetime) -> None:
    insert = postgresql_insert if session.get_bind().dialect.name == "postgresql" else sqlite_insert
    session.execute(
        insert(LoginThrottle)
        .values(key=key, failures=0, next_try_at=now)
        .on_conflict_do_nothing(index_elements=["key"])
    )
