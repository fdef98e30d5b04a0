"""The inspection report of a flight, built for aircraft maintenance: one content for PDF, CSV and JSON alike, its
header and structure frame as entered per flight, a completeness check, and a lead's sign-off.

The content (`report_json`) is the header (aircraft, zone, task card and references, method, equipment, lighting,
inspector, work orders, when the recording was made), the structure frame positions are given in, the sign-off and
whether the report is still a draft, what is missing before it is complete, a summary, and one row per finding
(server/reports/rows.py). The CSV is those rows, each led by the header's columns. The PDF is rendered by WeasyPrint
from template.html: the header with a signature block and the completeness check, the location diagram, the table,
and a page per finding that needs action with its clean crops, scale bars and the frame it was seen in; every page
is marked DRAFT until a sign-off of the current state.
"""

from __future__ import annotations

import csv
import io
from collections import Counter
from datetime import datetime
from pathlib import Path
from typing import Any

from jinja2 import Environment, FileSystemLoader, select_autoescape
from sqlalchemy import select
from sqlalchemy.orm import Session

from iiw.server.exports import neutralised
from iiw.server.flights.worklist import recorded_at
from iiw.server.models import Flight, Signoff
from iiw.server.reports.metadata import HEADER_FIELDS, METHODS, ReportMetadata, metadata_of, missing_fields
from iiw.server.reports.pages import diagram, finding_page
from iiw.server.reports.rows import flight_times, report_rows, row_columns
from iiw.server.reports.signoff import signable_state, signoff_status
from iiw.server.reviews.service import SEVERITIES, STATUSES, reviewers
from iiw.server.structures.frame import WORLD_FRAME, StructureFrame, frame_of

_templates = Environment(loader=FileSystemLoader(Path(__file__).parent), autoescape=select_autoescape(["html"]))


def add_signoff(session: Session, *, flight: Flight, lead: str, statement: str) -> Signoff:
    """Sign the flight's reported run off in its current review state (Conflict while a reported finding has no
    disposition)."""
    signoff = Signoff(
        flight_id=flight.id,
        signed_by=lead,
        statement=statement.strip() or "Signed off.",
        run_number=flight.reported_run,
        signed_state=signable_state(session, flight=flight),
    )
    session.add(signoff)
    session.flush()
    return signoff


def signoffs(session: Session, *, flight_id: int) -> list[Signoff]:
    return list(session.scalars(select(Signoff).where(Signoff.flight_id == flight_id).order_by(Signoff.id)))


def set_report_metadata(session: Session, *, flight: Flight, metadata: ReportMetadata) -> ReportMetadata:
    """Replace the flight's report header (the caller commits)."""
    flight.report_metadata = metadata.model_dump(mode="json")
    session.flush()
    return metadata


def set_structure_frame(session: Session, *, flight: Flight, frame: StructureFrame | None) -> StructureFrame | None:
    """Replace the flight's structure frame, or remove it with None (the caller commits)."""
    flight.structure_frame = None if frame is None else frame.model_dump(mode="json")
    session.flush()
    return frame


def reporting_frame(flight: Flight) -> StructureFrame:
    """The frame the report gives positions in: the flight's structure frame, else its world frame."""
    return frame_of(flight.structure_frame) or WORLD_FRAME


def report_json(session: Session, *, flight: Flight) -> dict[str, Any]:
    """The report's whole content. "header" is flat (the CSV's leading columns), "findings" its rows (rows.py), and
    "completeness" what it lacks; "draft" until a lead's sign-off of its current state."""
    frame = reporting_frame(flight)
    rows = report_rows(session, flight=flight, frame=frame)
    signed = signoffs(session, flight_id=flight.id)
    signoff: dict[str, Any] | None = None
    if signed:
        latest = signed[-1]
        signoff = {
            "by": latest.signed_by,
            "at": latest.at.isoformat(),
            "statement": latest.statement,
            **signoff_status(session, flight=flight, signoff=latest),
        }
    # A report is a draft until a sign-off of what it now says (one that kept no state stands).
    draft = signoff is None or signoff["changed"] is True
    metadata = metadata_of(flight.report_metadata)
    recorded, recorded_from = recorded_at(session, flight=flight)
    start, last = flight_times(session, flight=flight)
    header = {
        "structure": f"{flight.structure.kind} {flight.structure.identifier}",
        "flight": flight.name,
        "recorded": recorded.isoformat(),
        "recorded_from": recorded_from,
        **metadata.model_dump(mode="json"),
        "structure_frame": frame.description or "defined for this flight",
        # True when the recording does not look like a structure surface (pipelines.domain); None when unchecked.
        "out_of_domain": None if flight.domain_check is None else not flight.domain_check["in_domain"],
        "reported_run": flight.reported_run,
        "signed_off_by": signoff["by"] if signoff else None,
        "signed_off_at": signoff["at"] if signoff else None,
        "draft": draft,
    }
    return {
        "structure": {"kind": flight.structure.kind, "identifier": flight.structure.identifier},
        "flight": {
            "id": flight.id,
            "name": flight.name,
            "status": flight.status,
            "recorded": recorded.isoformat(),
            "recorded_from": recorded_from,
            "ingested": flight.created_at.isoformat(),
            "frames": flight.frame_count,
            "duration_s": None if start is None or last is None else round(last - start, 2),
            "domain_check": flight.domain_check,
        },
        "header": header,
        "structure_frame": {
            "defined": flight.structure_frame is not None,
            "frame": frame.model_dump(mode="json"),
            "columns": {axis.name: [axis.column, axis.sigma_column] for axis in frame.axes},
        },
        "inspectors": reviewers(session, flight_id=flight.id),
        "reported_run": flight.reported_run,
        "signoff": signoff,
        "draft": draft,
        "completeness": completeness(flight, rows, metadata, signoff=signoff),
        "summary": _summary(rows),
        "findings": rows,
    }


def completeness(
    flight: Flight, rows: list[dict[str, Any]], metadata: ReportMetadata, *, signoff: dict[str, Any] | None
) -> dict[str, Any]:
    """What the report still lacks: {"complete", "missing": [one line each], "unreviewed": [finding ids]}."""
    unreviewed = [r["id"] for r in rows if r["disposition"] is None]
    unrated = [r["id"] for r in rows if r["needs_action"] and r["severity"] is None]
    missing = []
    if unreviewed:
        missing.append(f"{len(unreviewed)} of {len(rows)} findings without a disposition: {_ids(unreviewed)}")
    if unrated:
        missing.append(f"{_findings(len(unrated))} needing action without a severity: {_ids(unrated)}")
    empty = missing_fields(metadata, structure_kind=flight.structure.kind)
    if empty:
        missing.append(f"header fields not entered: {', '.join(empty)}")
    if flight.structure_frame is None:
        missing.append("no structure frame: positions are in the flight's world frame")
    if signoff is None:
        missing.append("not signed off")
    elif signoff["changed"]:
        missing.append("changed since sign-off: a lead signs off again")
    return {"complete": not missing, "missing": missing, "unreviewed": unreviewed}


def _findings(count: int) -> str:
    return f"{count} finding{'' if count == 1 else 's'}"


def _ids(ids: list[int]) -> str:
    shown = ", ".join(f"F{i}" for i in ids[:12])
    return shown + (f" and {len(ids) - 12} more" if len(ids) > 12 else "")


def report_csv(session: Session, *, flight: Flight) -> str:
    """The report's rows, each led by the header's columns (the JSON's "header")."""
    data = report_json(session, flight=flight)
    columns = [*data["header"], *row_columns(reporting_frame(flight))]
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in data["findings"]:
        writer.writerow({k: neutralised(v) for k, v in {**data["header"], **row}.items()})
    return out.getvalue()


def report_html(session: Session, *, flight: Flight, data_dir: Path) -> str:
    """The PDF's HTML: report_json's content with the diagram and the pages of the findings that need action."""
    data = report_json(session, flight=flight)
    frame = reporting_frame(flight)
    start = flight_times(session, flight=flight)[0] or 0.0
    pages = [
        finding_page(session, row, data_dir=data_dir, start=start) for row in data["findings"] if row["needs_action"]
    ]
    return _templates.get_template("template.html").render(
        report=data,
        frame=frame,
        pages=pages,
        diagram=diagram(session, flight=flight, frame=frame, rows=data["findings"], data_dir=data_dir),
        header_fields=HEADER_FIELDS,
        methods=METHODS,
        generated=datetime.now().astimezone(),
    )


def report_pdf(session: Session, *, flight: Flight, data_dir: Path) -> bytes:
    from weasyprint import HTML

    return HTML(string=report_html(session, flight=flight, data_dir=data_dir)).write_pdf()


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    by_status = Counter(row["status"] for row in rows)
    by_severity = Counter(row["severity"] or "unset" for row in rows)
    return {
        "findings": len(rows),
        "needs_action": sum(row["needs_action"] for row in rows),
        "by_status": {status: by_status.get(status, 0) for status in STATUSES},
        "by_severity": {severity: by_severity.get(severity, 0) for severity in (*SEVERITIES, "unset")},
    }
