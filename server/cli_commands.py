"""What each `iiw` command does. Parsing lives in server.cli; the work lives in the services."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from iiw.server.cli_support import frame_policy_from, open_database, progress_bar, run_summary
from iiw.server.config import Settings, get_settings
from iiw.server.errors import BadInput

if TYPE_CHECKING:
    from iiw.pipelines.sample.trajectory import Trajectory

DEMO_FLIGHT = "sample-line-s0"


def _report_flight(factory, flight_id: int) -> None:
    from iiw.server.flights.service import get_flight

    with factory() as session:
        flight = get_flight(session, flight_id)
        run = flight.runs[-1]
        processed = run.pipeline.get("frame_policy", {}).get("processed_frames")
        skipped = "" if processed is None or len(processed) == flight.frame_count else f" ({len(processed)} processed)"
        print(f"{flight.name}: {flight.frame_count} frames{skipped}, {run_summary(run)}", file=sys.stderr)


def sample_flight(args: argparse.Namespace) -> int:
    from iiw.pipelines.sample.options import RenderOptions
    from iiw.pipelines.sample.variation import Variation
    from iiw.server.localization.cli import render_options_from

    options = render_options_from(args)
    clock_and_size = {}
    if args.frame_rate is not None:
        clock_and_size["frame_rate_hz"] = args.frame_rate
    if args.image_size is not None:
        clock_and_size["image_size"] = tuple(int(v) for v in args.image_size.split("x"))
    if clock_and_size:
        options = dataclasses.replace(options or RenderOptions(), **clock_and_size)
    path = write_sample_flight(
        args.out,
        trajectory=args.trajectory,
        seed=args.seed,
        frames=args.frames,
        layout=args.format,
        options=options,
        variation=Variation.draw(args.seed) if args.randomise else None,
    )
    print(path)
    return 0


def write_sample_flight(
    out: Path, *, trajectory: Trajectory, seed: int, frames: int | None, layout: str, options=None, variation=None
) -> Path:
    """options: pipelines.sample.options.RenderOptions (standoff, depth noise, stereo, frame rate, image size),
    None for the defaults. variation: pipelines.sample.variation.Variation, None for the default flight."""
    from iiw.pipelines.sample import generate_flight

    if frames is not None and frames < 1:
        raise BadInput(f"--frames must be at least 1, not {frames}")
    # A stereo recording needs the right camera rendered (a 0.1 m baseline, the sample's stereo rig).
    from iiw.pipelines.sample.options import RenderOptions

    if options is None and layout == "stereo":
        options = RenderOptions(stereo_baseline_m=0.1)
    flight = generate_flight(trajectory=trajectory, seed=seed, frames=frames, options=options, variation=variation)
    with progress_bar(f"rendering {flight.name}") as bar:
        task = bar.add_task("render", total=flight.frame_count)
        return flight.write(out, layout=layout, progress=lambda _written: bar.advance(task))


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
        localization={**args.localization, "gate_m": args.gate_mm / 1000.0, "locator": args.locator},
        stereo=args.stereo,
        frame_policy=frame_policy_from(args),
    )
    if args.workers is not None and args.workers < 0:
        raise BadInput(f"--workers must be 0 (this process) or more, not {args.workers}")
    structure_model = structure_model_from(args)
    factory = open_database(settings)
    fingerprint = recording_fingerprint(args.path)
    if not args.allow_duplicate:
        with factory() as session:
            check_duplicate(session, fingerprint, path=str(args.path))
    if recording.skipped:
        print(
            f"{args.path}: skipped {recording.skipped} listed frame(s) with no image file or no pose", file=sys.stderr
        )
    report_recording(recording, args.path)
    with progress_bar(f"ingesting {recording.name}") as bar:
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
            workers=args.workers,
        )
    _report_flight(factory, flight_id)
    print(flight_id)
    return 0


def findings(args: argparse.Namespace) -> int:
    from iiw.server.findings.service import export_csv, export_json
    from iiw.server.flights.service import get_flight

    factory = open_database()
    with factory() as session:
        flight = get_flight(session, args.flight)
        if args.format == "csv":
            sys.stdout.write(export_csv(session, flight=flight, include_weak=args.include_weak))
        else:
            print(json.dumps(export_json(session, flight=flight, include_weak=args.include_weak), indent=2))
    return 0


def detector_params(args: argparse.Namespace) -> dict:
    """--params, with --model PATH (a neural detector's model file) folded in as its `model` parameter: the CLI is
    the local operator, so the file's folder joins the model folders (before IIW_MODELS_DIR) and the detector gets
    its name."""
    from iiw.pipelines.detect.onnx_model import use_model_folders

    model = getattr(args, "model", None)
    if model is not None and not model.is_file():
        raise BadInput(f"{model}: no such file")
    own = get_settings().models_dir
    use_model_folders(*([model.parent] if model is not None else []), *([own] if own else []))
    return {**args.params, "model": model.name} if model is not None else args.params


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
    factory = open_database(settings)
    with factory() as session:
        existing = [f for f in list_flights(session) if f.name == DEMO_FLIGHT and f.status == "complete"]
    if existing:
        flight_id = existing[0].id
    else:
        recording_dir = settings.data_dir / "recordings" / DEMO_FLIGHT
        if not (recording_dir / "manifest.json").is_file():
            write_sample_flight(recording_dir, trajectory="line", seed=0, frames=None, layout="native")
        recording = open_recording(recording_dir)
        with progress_bar(f"ingesting {recording.name}") as bar:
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
    # Forwarded headers are the app's to judge (IIW_TRUSTED_PROXIES, server.main), never uvicorn's loopback default.
    app = create_app(settings.model_copy(update={"host": host}))  # --host decides the default of Secure cookies
    uvicorn.run(
        app,
        host=host,
        port=port,
        log_level="warning",
        proxy_headers=False,
        timeout_keep_alive=settings.keep_alive_s,
    )
