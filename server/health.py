"""GET /api/health: the service answers and its database is reachable at the migration head."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from sqlalchemy.exc import SQLAlchemyError

from iiw.server.auth.access import public
from iiw.server.db import current_revision, head_revision

router = APIRouter(tags=["health"])


class HealthOut(BaseModel):
    status: str
    database: str
    migration: str | None


@router.get("/api/health", response_model=HealthOut, responses={503: {"model": HealthOut}})
@public
def health(request: Request) -> HealthOut | JSONResponse:
    head = head_revision()
    try:
        current = current_revision(request.app.state.engine)
    except SQLAlchemyError:
        return JSONResponse(HealthOut(status="error", database="unreachable", migration=None).model_dump(), 503)
    if current != head:
        body = HealthOut(status="error", database=f"at migration {current}, not {head}", migration=current)
        return JSONResponse(body.model_dump(), 503)
    return HealthOut(status="ok", database="ok", migration=head)
