"""`iiw report FLIGHT --out FILE.pdf|.csv|.json`, and `iiw structure-frame FLIGHT [--set FILE.json | --clear]`."""

from __future__ import annotations

import argparse
import json
import os
from collections.abc import Callable
from pathlib import Path

from iiw.server.cli_support import open_database
from iiw.server.errors import BadInput

FORMATS = (".pdf", ".csv", ".json")


def add_commands(command: Callable[..., argparse.ArgumentParser]) -> None:
    report = command("report", write_report, "Write a flight's inspection report (PDF, CSV or JSON by extension).")
    report.add_argument("flight", help="flight id or name")
    report.add_argument("--out", type=Path, required=True, metavar="FILE", help="FILE.pdf, FILE.csv or FILE.json")
    frame = command(
        "structure-frame",
        structure_frame,
        "Print a flight's structure frame (JSON), or set it from a frame file, or clear it.",
    )
    frame.add_argument("flight", help="flight id or name")
    change = frame.add_mutually_exclusive_group()
    change.add_argument("--set", type=Path, metavar="FILE.json", help="the frame file (an origin and three axes)")
    change.add_argument("--clear", action="store_true", help="remove it: the report uses the flight's world frame")


def write_report(args: argparse.Namespace) -> int:
    from iiw.server.config import get_settings
    from iiw.server.flights.service import get_flight
    from iiw.server.reports.service import report_csv, report_json, report_pdf

    suffix = args.out.suffix.lower()
    if suffix not in FORMATS:
        raise BadInput(f"--out must end in {', '.join(FORMATS)}, not {args.out.name!r}")
    if not args.out.parent.is_dir():
        raise BadInput(f"the folder {str(args.out.parent)!r} does not exist")
    settings = get_settings()
    with open_database(settings)() as session:
        flight = get_flight(session, args.flight)
        if suffix == ".pdf":
            body = report_pdf(session, flight=flight, data_dir=settings.data_dir)
        elif suffix == ".csv":
            body = report_csv(session, flight=flight).encode()
        else:
            body = (json.dumps(report_json(session, flight=flight), indent=2) + "\n").encode()
    # Written beside and renamed, so a failure never leaves half a report.
    partial = args.out.with_name(f".{args.out.name}.partial")
    partial.write_bytes(body)
    os.replace(partial, args.out)
    print(args.out)
    return 0


def structure_frame(args: argparse.Namespace) -> int:
    from iiw.server.db import transaction
    from iiw.server.flights.service import get_flight
    from iiw.server.reports.service import set_structure_frame
    from iiw.server.structures.frame import MAX_FRAME_FILE_BYTES, frame_of, parse_frame_file

    frame = None
    if args.set is not None:
        if not args.set.is_file():
            raise BadInput(f"{args.set}: does not exist")
        with args.set.open("rb") as file:  # read no more than a frame file may hold, then one byte to tell
            frame = parse_frame_file(file.read(MAX_FRAME_FILE_BYTES + 1), name=str(args.set))
    with transaction(open_database()) as session:
        flight = get_flight(session, args.flight)
        if args.set is not None or args.clear:
            set_structure_frame(session, flight=flight, frame=frame)
        stored = frame_of(flight.structure_frame)
    print(json.dumps(None if stored is None else stored.model_dump(mode="json"), indent=2))
    return 0
