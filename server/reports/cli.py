"""`iiw report FLIGHT --out FILE.pdf|.csv|.json`."""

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
