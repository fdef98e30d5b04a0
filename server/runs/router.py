"""/api/flights/{flight_id}/runs: list, start (in the background, with progress) and compare processing runs."""

from __future__ import annotations

import logging
import threading
from typing import Annotated

from fastapi import APIRouter, Query, Request

from iiw.pipelines.errors import PipelineError
from iiw.server.api import SessionDep, SettingsDep
from iiw.server.errors import DomainError
from iiw.server.executor.service import executor_for
from iiw.server.flights.service import get_flight
from iiw.server.runs.compare import compare_runs
from iiw.server.runs.pipeline import PipelineChoice
from iiw.server.runs.process import execute_run, start_run
from iiw.server.runs.schemas import ComparisonOut, RunOut, RunRequest
from iiw.server.runs.service import get_run, list_runs

router = APIRouter(prefix="/api/flights/{flight_id}/runs", tags=["runs"])
_log = logging.getLogger(__name__)


@router.get("", response_model=list[RunOut], summary="A flight's processing runs, by number (run 1: the ingest)")
def runs(flight_id: str, session: SessionDep) -> list[RunOut]:
    return [RunOut.of(run) for run in list_runs(session, flight_id=get_flight(session, flight_id).id)]


@router.post(
    "",
    response_model=RunOut,
    status_code=202,
    summary="Process the flight's stored frames again as a new run; poll the run for progress",
)
def start(flight_id: str, body: RunRequest, request: Request, session: SessionDep, settings: SettingsDep) -> RunOut:
    flight = get_flight(session, flight_id)
    chain = (flight.default_chain or []) if body.chain is None else [step.model_dump() for step in body.chain]
    choice = PipelineChoice(
        detector=body.detector,
        params=body.params,
        chain=tuple(chain),
        gate_m=flight.fusion_gate_m if body.gate_mm is None else body.gate_mm / 1000.0,
    )
    factory = request.app.state.session_factory
    started = start_run(factory, flight_ref=flight.id, choice=choice)
    threading.Thread(
        target=_execute_in_background,
        args=(factory, started, settings),
        daemon=True,
        name=f"run-{started.flight_id}-{started.number}",
    ).start()
    with factory() as fresh:
        return RunOut.of(get_run(fresh, flight_id=flight.id, number=started.number))


@router.get("/compare", response_model=ComparisonOut, summary="Findings gained and lost between two runs")
def compare(
    flight_id: str,
    session: SessionDep,
    base: Annotated[int, Query(ge=1, description="The run compared against")],
    other: Annotated[int, Query(ge=1, description="The run compared")],
    gate_mm: Annotated[float | None, Query(gt=0, description="Matching distance; default the flight's gate")] = None,
) -> ComparisonOut:
    flight = get_flight(session, flight_id)
    gate_m = None if gate_mm is None else gate_mm / 1000.0
    return ComparisonOut.of(compare_runs(session, flight=flight, base=base, other=other, gate_m=gate_m))


@router.get("/{number}", response_model=RunOut, summary="One run, with its progress")
def run(flight_id: str, number: int, session: SessionDep) -> RunOut:
    return RunOut.of(get_run(session, flight_id=get_flight(session, flight_id).id, number=number))


def _execute_in_background(factory, started, settings) -> None:
    try:
        execute_run(factory, started=started, data_dir=settings.data_dir, executor=executor_for(settings))
    except (DomainError, PipelineError):
        pass  # recorded on the run (status 'failed', its one-line error) for the console to show
    except Exception:
        _log.exception("processing run %s of flight %s failed", started.number, started.flight_id)
