"""Looking flights up. Ingest lives in server.flights.ingest."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from iiw.server.errors import NotFound
from iiw.server.models import Flight


def list_flights(session: Session) -> list[Flight]:
    """Every flight, newest first."""
    return list(session.scalars(select(Flight).order_by(Flight.id.desc())))


def get_flight(session: Session, ref: int | str) -> Flight:
    """The flight with id `ref` (an int or a string of digits) or, failing that, the name `ref`."""
    flight = None
    # str.isdigit also accepts superscripts and other scripts' digits, which int() refuses.
    if isinstance(ref, int) or (str(ref).isascii() and str(ref).isdigit()):
        flight = session.get(Flight, int(ref))
    if flight is None:
        flight = session.scalar(select(Flight).where(Flight.name == str(ref)))
    if flight is None:
        raise NotFound(f"no flight with id or name {str(ref)!r}")
    return flight
