"""The IIW console: the JSON API under /api, the browser pages and each flight's proxied 3D scene."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import Depends, FastAPI, Request
from fastapi.middleware.gzip import GZipMiddleware
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from sqlalchemy.exc import DataError
from starlette.concurrency import run_in_threadpool

from iiw.pipelines.errors import PipelineError
from iiw.server.assets import asset_dir
from iiw.server.auth.access import authorize, public
from iiw.server.auth.router import router as auth_router
from iiw.server.catalogue.router import router as catalogue_router
from iiw.server.comparison.router import router as comparison_router
from iiw.server.config import Settings, get_settings
from iiw.server.db import prepare_database, session_factory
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
from iiw.server.scene.service import SceneServers
from iiw.server.second_opinion.router import router as second_opinion_router
from iiw.server.uploads.router import router as uploads_router


def create_app(settings: Settings | None = None) -> FastAPI:
    """The app for `settings` (default: the IIW_ environment). Startup raises SchemaOutOfDate when the database is
    not at the migration head."""
    settings = settings or get_settings()
    keep_freed_image_buffers()  # previews and detection at frame rate: see server/enhance/buffers.py

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        engine = prepare_database(settings)
        app.state.engine = engine
        app.state.session_factory = session_factory(engine)
        app.state.scenes = SceneServers(host=settings.viser_host, first_port=settings.viser_port)
        # A flight left "live" was being recorded by a server that stopped: keep its frames, mark it failed.
        fail_orphaned_sessions(app.state.session_factory)
        try:
            yield
        finally:
            # Off the event loop: proxied scene sockets still need it to close while their viser servers stop.
            await run_in_threadpool(app.state.scenes.stop_all)
            engine.dispose()

    app = FastAPI(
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

    @app.exception_handler(DomainError)
    async def domain_error(_: Request, error: DomainError) -> JSONResponse:
        return JSONResponse({"detail": str(error)}, status_code=error.status)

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

    _document_message_errors(app)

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


def _document_message_errors(app: FastAPI) -> None:
    """Make the OpenAPI say what a 422 really carries: FastAPI's list of validation errors, or the one-line
    message of a domain or pipeline error ({"detail": "..."})."""
    generate = app.openapi

    def openapi() -> dict:
        if app.openapi_schema is None:
            schema = generate()
            validation = schema.get("components", {}).get("schemas", {}).get("HTTPValidationError")
            if validation is not None:
                listed = validation["properties"]["detail"]
                validation["properties"]["detail"] = {
                    "title": "Detail",
                    "anyOf": [{k: v for k, v in listed.items() if k != "title"}, {"type": "string"}],
                }
        return app.openapi_schema

    app.openapi = openapi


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
