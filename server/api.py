"""Dependencies shared by the routers: the request's database session, the app's settings, and the page of a
long list a request asks for."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Query, Request
from sqlalchemy.orm import Session

from iiw.server.config import Settings


def get_session(request: Request) -> Iterator[Session]:
    """A read session per request; the API only reads, so nothing is committed."""
    with request.app.state.session_factory() as session:
        yield session


def get_app_settings(request: Request) -> Settings:
    return request.app.state.settings


# The longest page of a long list (findings, frames): an ordinary flight whole, a long flight's first thousand.
MAX_PAGE = 1000
MAX_OFFSET = 1_000_000_000  # beyond any flight; bounded so that no database is handed an out-of-range number
# The header in which a paged list says how many items the whole list holds.
TOTAL_HEADER = "X-Total-Count"


@dataclass(frozen=True)
class Page:
    """At most `limit` items of a list, from place `offset` (0-based) on."""

    limit: int
    offset: int


def get_page(
    limit: Annotated[int, Query(ge=1, le=MAX_PAGE, description="Most items on this page")] = MAX_PAGE,
    offset: Annotated[int, Query(ge=0, le=MAX_OFFSET, description="Items of the list skipped before this page")] = 0,
) -> Page:
    return Page(limit=limit, offset=offset)


SessionDep = Annotated[Session, Depends(get_session)]
SettingsDep = Annotated[Settings, Depends(get_app_settings)]
PageDep = Annotated[Page, Depends(get_page)]
