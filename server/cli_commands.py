"""What each `iiw` command does. Parsing lives in server.cli; the work lives in the services."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from iiw.server.config import Settings, get_settings
from iiw.server.errors import BadInput

DEMO_FLIGHT = "sample-line-s0"


def parse_intrinsics(text: str) -> tuple[float, float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4:
        raise argparse.ArgumentTypeError(f"expected four numbers fx,fy,cx,cy, got {text!r}")
    return values  # type: ignore[return-value]


def parse_json_object(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise argparse.ArgumentTypeError(f"not valid JSON ({error.msg} at character {error.pos}): {text!r}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object such as '{{\"threshold\": 0.5}}', got {text!r}")
    return value


def _progress(description: str) -> Progress:
    """A progress bar on stderr, so that stdout carries only the result (a path, a flight id).

    It is transient, so a failure leaves just its one error line; off a terminal it draws nothing.
    """
    console = Console(stderr=True)
    return Progress(
        TextColumn(description),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=True,
        redirect_stdout=False,
        disable=not console.is_terminal,
    )


def _report_flight(factory, flight_id: int) -> None:
    from iiw.server.flights.service import get_flight

    with factory() as session:
        flight = get_flight(session, flight_id)
        run = flight.runs[-1]
        print(
            f"{flight.name}: {flight.frame_count} frames, {len(run.detections)} detections, "
            f"{len(run.findings)} findings",
            file=sys.stderr,
        )


def _session_factory(settings: Settings):
    from iiw.server.db import prepare_database, session_factory

    return session_factory(prepare_database(settings))


def sample_flight(args: argparse.Namespace) -> int:
    from iiw.server.localization.cli import render_options_from

    path = write_sample_flight(
        args.out,
        trajectory=args.trajectory,
        seed=args.seed,
        frames=args.frames,
        layout=args.format,
        options=render_options_from(args),
    )
    print(path)
    return 0


def write_sample_flight(
    out: Path, *, trajectory: str, seed: int, frames: int | None, layout: str, options=None
) -> Path:
    """options: pipelines.sample.options.RenderOptions (standoff, depth noise, stereo), None for the defaults."""
    from iiw.pipelines.recordings.writers import write_native, write_tum
    from iiw.pipelines.sample import generate_flight

    if frames is not None and frames < 1:
        raise BadInput(f"--frames must be at least 1, not {frames}")
    # A stereo recording needs the right camera rendered (a 0.1 m baseline, the sample's stereo rig).
    from iiw.pipelines.sample.options import RenderOptions

    if options is None and layout == "stereo":
        options = RenderOptions(stereo_baseline_m=0.1)
    flight = generate_flight(trajectory=trajectory, seed=seed, frames=frames, options=options)
    with _progress(f"rendering {flight.name}") as bar:
        task = bar.add_task("render", total=flight.frame_count)
        advance = lambda _i: bar.advance(task)  # noqa: E731
        if layout == "tum":
            return write_tum(
                out, camera=flight.camera, frames=flight.frames(), ground_truth=flight.ground_truth, progress=advance
            )
        if layout != "native":
            from iiw.pipelines.recordings.file_writers import write_file_recording

            return write_file_recording(
                out, layout=layout, camera=flight.camera, frames=flight.frames(), progress=advance
            )
        return write_native(
            out,
            name=flight.name,
            structure=flight.structure,
            camera=flight.camera,
            frames=flight.frames(),
            ground_truth=flight.ground_truth,
            progress=advance,
        )


def ingest(args: argparse.Namespace) -> int:
    from iiw.pipelines.recordings import open_recording
    from iiw.server.flights.ingest import PipelineChoice, ingest_recording

    settings = get_settings()
    if args.gate_mm <= 0:
        raise BadInput(f"--gate-mm must be positive, not {args.gate_mm}")
    from iiw.pipelines.recordings.fingerprint import recording_fingerprint
    from iiw.server.localization.cli import structure_model_from
    from iiw.server.recordings.cli import options_from, report_recording
    from iiw.server.recordings.service import check_duplicate

    recording = open_recording(
        args.path,
        format=args.format,
        intrinsics=args.intrinsics,
        options=options_from(args),
        pose_time_offset_s=args.pose_time_offset,
    )
    choice = PipelineChoice(
        detector=args.detector,
        params=detector_params(args),
        gate_m=args.gate_mm / 1000.0,
        locator=args.locator,
        localization=args.localization,
        stereo=args.stereo,
    )
    structure_model = structure_model_from(args)
    factory = _session_factory(settings)
    fingerprint = recording_fingerprint(args.path)
    if not args.allow_duplicate:
        with factory() as session:
            check_duplicate(session, fingerprint, path=str(args.path))
    if recording.skipped:
        print(
            f"{args.path}: skipped {recording.skipped} listed frame(s) with no image file or no pose", file=sys.stderr
        )
    report_recording(recording, args.path)
    with _progress(f"ingesting {recording.name}") as bar:
        task = bar.add_task("ingest", total=recording.frame_count)
        flight_id = ingest_recording(
            factory,
            recording=recording,
            data_dir=settings.data_dir,
            choice=choice,
            name=args.name,
            progress=lambda done, _total: bar.update(task, completed=done),
            fingerprint=fingerprint,
            structure_model=structure_model,
        )
    _report_flight(factory, flight_id)
    print(flight_id)
    return 0


def findings(args: argparse.Namespace) -> int:
    from iiw.server.findings.service import export_csv, export_json
    from iiw.server.flights.service import get_flight

    factory = _session_factory(get_settings())
    with factory() as session:
        flight = get_flight(session, args.flight)
        if args.format == "csv":
            sys.stdout.write(export_csv(session, flight=flight))
        else:
            print(json.dumps(export_json(session, flight=flight), indent=2))
    return 0


def detector_params(args: argparse.Namespace) -> dict:
    """--params, with --model PATH (a neural detector's model file) folded in as its `model` parameter."""
    model = getattr(args, "model", None)
    return {**args.params, "model": str(model)} if model is not None else args.params


def detect(args: argparse.Namespace) -> int:
    from iiw.server.detect_stills import detect_stills

    results = detect_stills(
        args.images, detector=args.detector, params=detector_params(args), masks_dir=args.masks, sweep=args.sweep
    )
    if args.format == "json":
        print(json.dumps({"results": results}, indent=2))
    else:
        for result in results:
            print(f"{result['image']}: {len(result['detections'])} detection(s)")
            for d in result["detections"]:
                print(f"  {d['kind']} {d['confidence']:.2f} bbox={d['bbox']}")
    return 0


def db_upgrade(args: argparse.Namespace) -> int:
    from iiw.server.db import current_revision, make_engine, upgrade

    settings = get_settings()
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    url = settings.resolved_database_url
    upgrade(url, args.revision)
    print(f"database at revision {current_revision(make_engine(url))}")
    return 0


def db_current(_args: argparse.Namespace) -> int:
    from iiw.server.db import current_revision, head_revision, make_engine

    engine = make_engine(get_settings().resolved_database_url)
    print(f"current: {current_revision(engine) or 'none'}  latest: {head_revision()}")
    return 0


def serve(args: argparse.Namespace) -> int:
    settings = get_settings()
    _serve(settings, host=args.host or settings.host, port=args.port or settings.port)
    return 0


def demo(args: argparse.Namespace) -> int:
    """Prepare the demo flight (build and ingest it once) then serve the console."""
    from iiw.pipelines.recordings import open_recording
    from iiw.server.flights.ingest import ingest_recording
    from iiw.server.flights.service import list_flights

    settings = get_settings()
    factory = _session_factory(settings)
    with factory() as session:
        existing = [f for f in list_flights(session) if f.name == DEMO_FLIGHT and f.status == "complete"]
    if existing:
        flight_id = existing[0].id
    else:
        recording_dir = settings.data_dir / "recordings" / DEMO_FLIGHT
        if not (recording_dir / "manifest.json").is_file():
            write_sample_flight(recording_dir, trajectory="line", seed=0, frames=None, layout="native")
        recording = open_recording(recording_dir)
        with _progress(f"ingesting {recording.name}") as bar:
            task = bar.add_task("ingest", total=recording.frame_count)
            flight_id = ingest_recording(
                factory,
                recording=recording,
                data_dir=settings.data_dir,
                progress=lambda done, _t: bar.update(task, completed=done),
            )
        _report_flight(factory, flight_id)
    from iiw.server.auth.cli import DEMO_ROLE, ensure_demo_account

    name, password = ensure_demo_account(factory)
    # On stderr, so stdout stays the flight id; the password is new on every run and shown only here.
    print(f"demo account: user {name!r}, password {password!r} ({DEMO_ROLE})", file=sys.stderr)
    if args.no_serve:
        print(flight_id)
        return 0
    port = args.port or settings.port
    print(f"demo flight: http://{settings.host}:{port}/flights/{flight_id}")
    _serve(settings, host=settings.host, port=port)
    return 0


def _serve(settings: Settings, *, host: str, port: int) -> None:
    import uvicorn

    from iiw.server.db import prepare_database
    from iiw.server.main import create_app

    prepare_database(settings)  # fail here, with one line, rather than inside uvicorn's startup
    print(f"IIW console: http://{host}:{port}/  (API docs at /docs; Ctrl+C stops)", flush=True)
    uvicorn.run(create_app(settings), host=host, port=port, log_level="warning")
