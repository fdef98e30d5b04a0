"""/api/flights/{flight_id}/runs: list, start (in the background, with progress), compare and promote processing
runs. A new run is a candidate; it becomes what the flight reports only when a lead promotes it (server.runs.promotion),
or on completion when a lead started it with "promote": true."""

from __future__ import annotations

import logging
import threading
from typing import Annotated

from fastapi import APIRouter, Query, Request
from sqlalchemy import func, select

from iiw.pipelines.errors import PipelineError
from iiw.server.api import SessionDep, SettingsDep
from iiw.server.auth.access import PrincipalDep, requires
from iiw.server.auth.service import Forbidden, Role
from iiw.server.db import transaction
from iiw.server.edge import check_chain_length
from iiw.server.errors import DomainError, TooBusy
from iiw.server.executor.service import executor_for
from iiw.server.flights.service import get_flight
from iiw.server.models import ProcessingRun
from iiw.server.runs.compare import compare_runs
from iiw.server.runs.process import execute_run, rerun_choice, start_run
from iiw.server.runs.promotion import promote_run
from iiw.server.runs.schemas import ComparisonOut, PromotionOut, RunOut, RunRequest
from iiw.server.runs.service import get_run, list_runs

router = APIRouter(prefix="/api/flights/{flight_id}/runs", tags=["runs"])
_log = logging.getLogger(__name__)
_starting = threading.Lock()


@router.get("", response_model=list[RunOut], summary="A flight's processing runs, by number (run 1: the ingest)")
def runs(flight_id: str, session: SessionDep) -> list[RunOut]:
    return [RunOut.of(run) for run in list_runs(session, flight_id=get_flight(session, flight_id).id)]


@router.post(
    "",
    response_model=RunOut,
    status_code=202,
    summary="Process the flight's stored frames again as a new run; poll the run for progress",
)
def start(
    flight_id: str,
    body: RunRequest,
    request: Request,
    session: SessionDep,
    settings: SettingsDep,
    principal: PrincipalDep,
) -> RunOut:
    if body.promote and principal.role < Role.lead:
        raise Forbidden(
            f"{principal.name} is a {principal.role.name}; a run that replaces what the flight reports needs a lead "
            "(start it without promote: it stays a candidate until a lead promotes it)"
        )
    flight = get_flight(session, flight_id)
    chain = (flight.default_chain or []) if body.chain is None else [step.model_dump() for step in body.chain]
    check_chain_length(chain, max_steps=settings.max_chain_steps)
    choice = rerun_choice(
        flight,
        detector=body.detector,
        params=body.params,
        chain=chain,
        gate_m=None if body.gate_mm is None else body.gate_mm / 1000.0,
    )
    factory = request.app.state.session_factory
    with _starting:  # the count and the start together, so that parallel requests cannot both pass the cap
        going = session.execute(
            select(func.count())
            .select_from(ProcessingRun)
            .where(ProcessingRun.flight_id == flight.id, ProcessingRun.status == "running")
            .execution_options(populate_existing=True)
        ).scalar_one()
        if going >= settings.max_runs_per_flight:
            raise TooBusy(
                f"flight {flight.id} already has {going} run(s) going, the most at once (IIW_MAX_RUNS_PER_FLIGHT); "
                "start this one when one has finished"
            )
        started = start_run(factory, flight_ref=flight.id, choice=choice)
    threading.Thread(
        target=_execute_in_background,
        args=(factory, started, settings, principal.name if body.promote else None),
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


@router.post(
    "/{number}/promote",
    response_model=PromotionOut,
    summary="Make a complete run the one the flight reports, carrying its reviews over (leads)",
)
@requires(Role.lead)
def promote(flight_id: str, number: int, request: Request, principal: PrincipalDep) -> PromotionOut:
    with transaction(request.app.state.session_factory) as session:
        flight = get_flight(session, flight_id)
        done = promote_run(session, flight=flight, number=number, actor=principal.name)
        return PromotionOut(
            run=RunOut.of(done.run), previous=done.previous, carried=done.carried, not_found_again=done.not_found_again
        )


@router.get("/{number}", response_model=RunOut, summary="One run, with its progress")
def run(flight_id: str, number: int, session: SessionDep) -> RunOut:
    return RunOut.of(get_run(session, flight_id=get_flight(session, flight_id).id, number=number))


def _execute_in_background(factory, started, settings, promoted_by: str | None) -> None:
    """Run it; `promoted_by`: the lead who asked for it to be promoted on completion."""
    try:
        execute_run(factory, started=started, data_dir=settings.data_dir, executor=executor_for(settings))
        if promoted_by is not None:
            with transaction(factory) as session:
                flight = get_flight(session, started.flight_id)
                promote_run(session, flight=flight, number=started.number, actor=promoted_by)
    except (DomainError, PipelineError):
        pass  # recorded on the run (status 'failed', its one-line error) for the console to show
    except Exception:
        _log.exception("processing run %s of flight %s failed", started.number, started.flight_id)
