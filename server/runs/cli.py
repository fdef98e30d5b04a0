"""`iiw process`, `iiw runs`, `iiw compare` and `iiw promote`: re-process a flight's stored frames, compare its runs
and choose the one it reports. The CLI is the local operator (whoever can reach the database): it may promote a
run, as a lead does over HTTP; the history names the operator's login as "NAME (local CLI)"."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from typing import Any

from iiw.server.cli_support import open_database, progress_bar, run_summary
from iiw.server.config import get_settings
from iiw.server.errors import BadInput


class _PipelineStep(argparse.Action):
    """--filter NAME and --detector NAME start a step; each --param key=value goes to the step before it."""

    def __call__(self, parser, namespace, value, option_string=None):
        steps = getattr(namespace, "steps", None) or []
        if option_string == "--param":
            if not steps:
                parser.error(f"--param {value} must follow the --filter or --detector it belongs to")
            key, separator, raw = value.partition("=")
            if not separator or not key:
                parser.error(f"--param expects key=value, not {value!r}")
            steps[-1][2][key] = _parse_value(raw)
        else:
            steps.append((option_string.lstrip("-"), value, {}))
        namespace.steps = steps


def _parse_value(raw: str) -> Any:
    """A number, true/false or JSON value as such; anything else as text (e.g. mode=anaglyph)."""
    try:
        return json.loads(raw)
    except json.JSONDecodeError:
        return raw


def add_commands(command: Callable[..., argparse.ArgumentParser]) -> None:
    """Register the subcommands through server.cli's `command(name, run, help)`."""
    process = command(
        "process",
        process_flight,
        "Process a flight's stored frames again with a filter chain and detector; prints the run number.",
    )
    process.add_argument("flight", help="flight id or name")
    process.add_argument(
        "--filter",
        action=_PipelineStep,
        metavar="NAME",
        help="add a registered filter to the chain (repeat, in order); without any, the flight's "
        "saved default chain is used",
    )
    process.add_argument(
        "--detector", action=_PipelineStep, metavar="NAME", help="registered detector (default baseline)"
    )
    process.add_argument(
        "--param",
        action=_PipelineStep,
        metavar="KEY=VALUE",
        help="parameter of the --filter or --detector just before it (repeat)",
    )
    process.add_argument("--gate-mm", type=float, help="fusion gate in mm (default: the flight's)")
    process.add_argument(
        "--promote",
        action="store_true",
        help="make the run the flight's reported run when it completes, carrying reviews over (else a candidate)",
    )
    process.set_defaults(steps=[])

    promote = command(
        "promote", promote_flight_run, "Make a complete run the one a flight reports, carrying reviews over."
    )
    promote.add_argument("flight", help="flight id or name")
    promote.add_argument("run", type=int, help="run number")

    runs = command("runs", list_flight_runs, "List a flight's processing runs.")
    runs.add_argument("flight", help="flight id or name")

    compare = command("compare", compare_flight_runs, "Findings gained and lost between two runs of a flight.")
    compare.add_argument("flight", help="flight id or name")
    compare.add_argument("base", type=int, help="run number compared against")
    compare.add_argument("other", type=int, help="run number compared")
    compare.add_argument("--gate-mm", type=float, help="matching distance in mm (default: the flight's fusion gate)")
    compare.add_argument("--format", choices=["text", "json"], default="text", help="output format (default text)")


def process_flight(args: argparse.Namespace) -> int:
    from iiw.pipelines.flight import DEFAULT_DETECTOR
    from iiw.server.executor.service import executor_for
    from iiw.server.flights.service import get_flight
    from iiw.server.runs.process import execute_run, rerun_choice, start_run

    settings = get_settings()
    filters = [{"name": name, "params": params} for kind, name, params in args.steps if kind == "filter"]
    detectors = [(name, params) for kind, name, params in args.steps if kind == "detector"]
    if len(detectors) > 1:
        raise BadInput("give --detector at most once")
    if args.gate_mm is not None and args.gate_mm <= 0:
        raise BadInput(f"--gate-mm must be positive, not {args.gate_mm}")
    detector, params = detectors[0] if detectors else (DEFAULT_DETECTOR, {})
    factory = open_database(settings)
    with factory() as session:
        flight = get_flight(session, args.flight)
        choice = rerun_choice(
            flight,
            detector=detector,
            params=params,
            chain=filters or flight.default_chain or [],
            gate_m=None if args.gate_mm is None else args.gate_mm / 1000.0,
        )
    started = start_run(factory, flight_ref=flight.id, choice=choice)
    with progress_bar(f"run {started.number} of {flight.name}") as bar:
        task = bar.add_task("process", total=flight.frame_count)
        execute_run(
            factory,
            started=started,
            data_dir=settings.data_dir,
            executor=executor_for(settings),
            progress=lambda done, _total: bar.update(task, completed=done),
        )
    with factory() as session:
        from iiw.server.runs.service import get_run

        run = get_run(session, flight_id=flight.id, number=started.number)
        print(f"{flight.name} run {run.number}: {run_summary(run)}", file=sys.stderr)
    if args.promote:
        _promote(factory, flight_ref=flight.id, number=started.number)
    print(started.number)
    return 0


def promote_flight_run(args: argparse.Namespace) -> int:
    _promote(open_database(), flight_ref=args.flight, number=args.run)
    return 0


def _promote(factory, *, flight_ref: int | str, number: int) -> None:
    import getpass

    from iiw.server.db import transaction
    from iiw.server.flights.service import get_flight
    from iiw.server.runs.promotion import promote_run

    with transaction(factory) as session:
        flight = get_flight(session, flight_ref)
        done = promote_run(session, flight=flight, number=number, actor=f"{getpass.getuser()} (local CLI)")
        print(
            f"{flight.name}: run {number} is reported (was run {done.previous}); {done.carried} reviews carried "
            f"over, {done.not_found_again} findings not found again",
            file=sys.stderr,
        )


def list_flight_runs(args: argparse.Namespace) -> int:
    from iiw.server.flights.service import get_flight
    from iiw.server.runs.service import list_runs

    with open_database()() as session:
        flight = get_flight(session, args.flight)
        for run in list_runs(session, flight_id=flight.id):
            filters = " > ".join(step["name"] for step in run.pipeline.get("filters", [])) or "no filters"
            detector = run.pipeline.get("detector", {}).get("name", "?")
            print(
                f"{run.number}\t{run.status}\t{run.frames_done}/{run.frame_count} frames\t"
                f"{len(run.findings)} findings\t{filters} | {detector}"
                + ("\treported" if run.number == flight.reported_run else "")
                + (f"\t{run.error}" if run.error else "")
            )
    return 0


def compare_flight_runs(args: argparse.Namespace) -> int:
    from iiw.server.findings.service import finding_record
    from iiw.server.flights.service import get_flight
    from iiw.server.runs.compare import compare_runs

    if args.gate_mm is not None and args.gate_mm <= 0:
        raise BadInput(f"--gate-mm must be positive, not {args.gate_mm}")
    with open_database()() as session:
        flight = get_flight(session, args.flight)
        result = compare_runs(
            session,
            flight=flight,
            base=args.base,
            other=args.other,
            gate_m=None if args.gate_mm is None else args.gate_mm / 1000.0,
        )
        if args.format == "json":
            print(
                json.dumps(
                    {
                        "flight": flight.name,
                        "base": result.base.number,
                        "other": result.other.number,
                        "gate_m": result.gate_m,
                        "matched": [
                            {
                                "base": finding_record(m.base),
                                "other": finding_record(m.other),
                                "distance_m": round(m.distance_m, 5),
                            }
                            for m in result.matched
                        ],
                        "gained": [finding_record(f) for f in result.gained],
                        "lost": [finding_record(f) for f in result.lost],
                    },
                    indent=2,
                )
            )
            return 0
        print(
            f"{flight.name}: run {result.other.number} against run {result.base.number} "
            f"(matched within {result.gate_m * 1000:.0f} mm): {len(result.matched)} kept, "
            f"{len(result.gained)} gained, {len(result.lost)} lost"
        )
        for sign, findings in (("+", result.gained), ("-", result.lost)):
            for f in findings:
                print(f"{sign} F{f.id} {f.kind} {f.confidence:.0%} at {f.x:.3f}, {f.y:.3f}, {f.z:.3f} m")
    return 0
