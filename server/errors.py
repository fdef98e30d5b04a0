"""Domain errors. Services raise them; the API and the CLI map them to a status or a message once, at the edge."""

from __future__ import annotations


class DomainError(Exception):
    """Base of the server's deliberate errors; `status` is the HTTP status the API answers with."""

    status = 400


class NotFound(DomainError):
    status = 404


class Conflict(DomainError):
    status = 409


class BadInput(DomainError):
    status = 422


class TooLarge(DomainError):
    """An upload over a configured limit (bytes sent, or what an archive unpacks to)."""

    status = 413


class TooBusy(DomainError):
    """More at once than a configured cap allows (runs of one flight): try again when one has finished."""

    status = 429


class SchemaOutOfDate(DomainError):
    status = 503
