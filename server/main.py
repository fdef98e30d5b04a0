"""The IIW console: the JSON API under /api, the browser pages and each flight's proxied 3D scene."""
from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.middleware.gzip import GZipMiddleware
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.concurrency import run_in_threadpool

from pipelines.errors import PipelineError
from server.assets import asset_dir
from server.catalogue.router import router as catalogue_router
from server.config import Settings, get_settings
from server.db import prepare_database, session_factory
from server.errors import DomainError
from server.findings.router import router as findings_router
from server.flights.router import router as flights_router
from server.frames.router import router as frames_router
from server.health import router as health_router
from server.scene.router import router as scene_router
from server.scene.service import SceneServers


def create_app(settings: Settings | None = None) -> FastAPI:
    """The app for `settings` (default: the IIW_ environment). Startup raises SchemaOutOfDate when the database is
    not at the migration head."""
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        engine = prepare_database(settings)
        app.state.engine = engine
        app.state.session_factory = session_factory(engine)
        app.state.scenes = SceneServers(host=settings.viser_host, first_port=settings.viser_port)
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
    )
    app.state.settings = settings
    app.add_middleware(GZipMiddleware, minimum_size=2048)

    @app.exception_handler(DomainError)
    async def domain_error(_: Request, error: DomainError) -> JSONResponse:
        return JSONResponse({"detail": str(error)}, status_code=error.status)

    @app.exception_handler(PipelineError)
    async def pipeline_error(_: Request, error: PipelineError) -> JSONResponse:
        return JSONResponse({"detail": str(error)}, status_code=422)

    for router in (health_router, flights_router, frames_router, findings_router, catalogue_router, scene_router):
        app.include_router(router)
    _serve_pages(app)
    return app


def _serve_pages(app: FastAPI) -> None:
    web = asset_dir("web")
    app.mount("/static", StaticFiles(directory=web), name="static")

    @app.get("/", include_in_schema=False)
    def flight_list_page() -> FileResponse:
        return FileResponse(web / "index.html")

    @app.get("/flights/{flight_id}", include_in_schema=False)
    def flight_page(flight_id: str) -> FileResponse:
        return FileResponse(web / "flight.html")
