"""The IIW console: the JSON API under /api, the browser pages and each flight's proxied 3D scene."""

from __future__ import annotations

import math
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import Depends, FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.gzip import GZipMiddleware
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from sqlalchemy.exc import DataError
from starlette.concurrency import run_in_threadpool
from uvicorn.middleware.proxy_headers import ProxyHeadersMiddleware

from iiw.pipelines.detect.onnx_model import use_model_folders
from iiw.pipelines.errors import PipelineError
from iiw.server.assets import asset_dir
from iiw.server.auth.access import authorize, public
from iiw.server.auth.router import router as auth_router
from iiw.server.catalogue.router import router as catalogue_router
from iiw.server.comparison.router import router as comparison_router
from iiw.server.config import Settings, get_settings
from iiw.server.db import prepare_database, session_factory
from iiw.server.edge import BodyLimit, SecurityHeaders
from iiw.server.enhance.buffers import keep_freed_image_buffers
from iiw.server.enhance.router import router as enhance_router
from iiw.server.errors import DomainError
from iiw.server.findings.router import router as findings_router
from iiw.server.flights.router import router as flights_router
from iiw.server.frames.router import router as frames_router
from iiw.server.health import router as health_router
from iiw.server.live.router import router as live_router
from iiw.server.live.service import fail_orphaned_sessions
from iiw.server.reports.router import router as reports_router
from iiw.server.reviews.router import router as reviews_router
from iiw.server.rivets.router import router as rivets_router
from iiw.server.runs.router import router as runs_router
from iiw.server.scene.router import router as scene_router
from iiw.server.scene.servers import SceneServers
from iiw.server.second_opinion.router import router as second_opinion_router
from iiw.server.uploads.router import router as uploads_router


def create_app(settings: Settings | None = None) -> FastAPI:
    """The app for `settings` (default: the IIW_ environment). Startup raises SchemaOutOfDate when the database is
    not at the migration head."""
    settings = settings or get_settings()
    use_model_folders(*([settings.models_dir] if settings.models_dir else []))
    keep_freed_image_buffers()  # previews and detection at frame rate: see server/enhance/buffers.py

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        engine = prepare_database(settings)
        app.state.engine = engine
        app.state.session_factory = session_factory(engine)
        app.state.scenes = SceneServers(
            host=settings.viser_host, first_port=settings.viser_port, max_points=settings.scene_max_points
        )
        # A flight left "live" was being recorded by a server that stopped: keep its frames, mark it failed.
        fail_orphaned_sessions(app.state.session_factory)
        app.state.live_sessions = {}  # flight id -> its open LiveSession, for the live status
        try:
            yield
        finally:
            # Off the event loop: proxied scene sockets still need it to close while their viser servers stop.
            await run_in_threadpool(app.state.scenes.stop_all)
            engine.dispose()

    app = _Console(
        title="IIW inspection console",
        summary="Cracks found in RGB-D inspection flights, located in 3D.",
        version="0.1.0",
        lifespan=lifespan,
        # The one access check: every route needs a session unless marked @public (server/auth/access.py).
        dependencies=[Depends(authorize)],
        responses={
            401: {"description": "Not signed in"},
            403: {"description": "The role is too low, or the X-CSRF-Token header is missing or wrong"},
        },
    )
    app.state.settings = settings
    app.add_middleware(GZipMiddleware, minimum_size=2048)
    app.add_middleware(BodyLimit, limit_for=lambda path: _body_limit(settings, path))
    app.add_middleware(SecurityHeaders)
    if settings.trusted_proxies:
        # Only these peers may say who the client is (X-Forwarded-For) and that it came over HTTPS; from anyone
        # else the headers are ignored, so a client cannot pick the address its failed sign-ins are counted under.
        app.add_middleware(ProxyHeadersMiddleware, trusted_hosts=settings.trusted_proxies)

    @app.exception_handler(DomainError)
    async def domain_error(_: Request, error: DomainError) -> JSONResponse:
        return JSONResponse({"detail": str(error)}, status_code=error.status)

    @app.exception_handler(RequestValidationError)
    async def invalid_request(_: Request, error: RequestValidationError) -> JSONResponse:
        # JSON has no NaN or infinity: a request that sent one (json.loads takes them) gets it back as text.
        return JSONResponse({"detail": _json_safe(jsonable_encoder(error.errors()))}, status_code=422)

    @app.exception_handler(PipelineError)
    async def pipeline_error(_: Request, error: PipelineError) -> JSONResponse:
        return JSONResponse({"detail": str(error)}, status_code=422)

    @app.exception_handler(DataError)
    @app.exception_handler(OverflowError)
    async def unstorable_value(_: Request, error: Exception) -> JSONResponse:
        # A value no column can hold (an id past 64 bits for SQLite, a NUL byte or an out-of-range number for
        # PostgreSQL) names nothing stored: the request's mistake, not a server error.
        if isinstance(error, OverflowError) and "SQLite INTEGER" not in str(error):
            raise error
        return JSONResponse(
            {
                "detail": "a value in the request is out of range for the database (an id or number "
                "too large, or text with a NUL character)"
            },
            status_code=422,
        )

    for router in (
        auth_router,
        health_router,
        flights_router,
        frames_router,
        findings_router,
        catalogue_router,
        scene_router,
        reviews_router,
        reports_router,
        second_opinion_router,
        comparison_router,
    ):
        app.include_router(router)
    app.include_router(uploads_router)
    app.include_router(live_router)
    app.include_router(enhance_router)
    app.include_router(runs_router)
    app.include_router(rivets_router)
    _serve_pages(app)
    return app


class _Console(FastAPI):
    """FastAPI whose OpenAPI says what a 422 really carries: FastAPI's list of validation errors, or the one-line
    message of a domain or pipeline error ({"detail": "..."})."""

    def openapi(self) -> dict[str, Any]:
        if self.openapi_schema is not None:
            return self.openapi_schema
        schema = super().openapi()  # also cached as self.openapi_schema, so the edit below is made once
        validation = schema.get("components", {}).get("schemas", {}).get("HTTPValidationError")
        if validation is not None:
            listed = validation["properties"]["detail"]
            validation["properties"]["detail"] = {
                "title": "Detail",
                "anyOf": [{k: v for k, v in listed.items() if k != "title"}, {"type": "string"}],
            }
        return schema


def _json_safe(value: Any) -> Any:
    """`value` with every non-finite float written as text."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    return value


def _body_limit(settings: Settings, path: str) -> tuple[int, str]:
    """The most bytes a request body to `path` may have, and the setting that says so."""
    if path == "/api/uploads":
        return settings.upload_max_bytes, "IIW_UPLOAD_MAX_BYTES"
    return settings.max_body_bytes, "IIW_MAX_BODY_BYTES"


def _serve_pages(app: FastAPI) -> None:
    web = asset_dir("web")
    app.mount("/static", StaticFiles(directory=web), name="static")

    # The pages are static shells; their data comes from the API, which needs a session.
    @app.get("/", include_in_schema=False)
    @public
    def flight_list_page() -> FileResponse:
        return FileResponse(web / "index.html")

    @app.get("/login", include_in_schema=False)
    @public
    def login_page() -> FileResponse:
        return FileResponse(web / "login.html")

    @app.get("/flights/{flight_id}", include_in_schema=False)
    @public
    def flight_page(flight_id: str) -> FileResponse:
        return FileResponse(web / "flight.html")
