"""The inspection report of a flight: one set of rows for PDF, CSV and JSON alike, and a lead's sign-off.

The PDF is rendered by WeasyPrint from template.html: structure and flight, inspectors and sign-off, a summary by
status and severity, a location diagram with numbered markers, and a page per confirmed finding with its crops,
position, size, disposition, notes and second opinions.
"""

from __future__ import annotations

import base64
import csv
import io
from collections import Counter
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
from jinja2 import Environment, FileSystemLoader, select_autoescape
from sqlalchemy import select
from sqlalchemy.orm import Session

from iiw.server.errors import NotFound
from iiw.server.exports import neutralised
from iiw.server.findings.service import list_findings, weak_evidence
from iiw.server.frames.storage import FlightStore, encode_jpeg
from iiw.server.models import Finding, Flight, ReviewEvent, SecondOpinion, Signoff
from iiw.server.reports.signoff import signable_state, signoff_status
from iiw.server.reviews.crops import detection_crop
from iiw.server.reviews.service import DISPOSITIONS, SEVERITIES, STATUSES, reviewers

CSV_COLUMNS = (
    "number",
    "id",
    "kind",
    "x_m",
    "y_m",
    "z_m",
    "length_mm",
    "confidence",
    "observations",
    "frames_in_view",
    "frames_detected",
    "weak_evidence",
    "status",
    "disposition",
    "severity",
    "notes",
    "reviewed_by",
    "reviewed_at",
    "second_opinion",
)
CROPS_PER_FINDING = 4
DIAGRAM_POINTS = 4000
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


def report_rows(session: Session, *, flight: Flight) -> list[dict[str, Any]]:
    """One row per finding of the flight (by id), numbered as in the location diagram: those its run reports and
    those an inspector reviewed (list_findings). frames_in_view, frames_detected: its evidence (None before that
    was kept)."""
    rows = []
    for number, finding in enumerate(list_findings(session, flight_id=flight.id, sort="id"), start=1):
        last = session.scalars(
            select(ReviewEvent).where(ReviewEvent.finding_id == finding.id).order_by(ReviewEvent.id.desc()).limit(1)
        ).first()
        opinion = session.scalars(
            select(SecondOpinion)
            .where(SecondOpinion.finding_id == finding.id)
            .order_by(SecondOpinion.id.desc())
            .limit(1)
        ).first()
        rows.append(
            {
                "number": number,
                "id": finding.id,
                "kind": finding.kind,
                "x_m": round(finding.x, 5),
                "y_m": round(finding.y, 5),
                "z_m": round(finding.z, 5),
                "length_mm": None if finding.length_mm is None else round(finding.length_mm, 1),
                "confidence": round(finding.confidence, 4),
                "observations": finding.observation_count,
                "frames_in_view": (finding.evidence or {}).get("frames_in_view"),
                "frames_detected": (finding.evidence or {}).get("frames_detected"),
                "weak_evidence": weak_evidence(finding),
                "status": finding.status,
                "disposition": finding.disposition,
                "severity": finding.severity,
                "notes": finding.notes,
                "reviewed_by": last.actor if last else None,
                "reviewed_at": last.at.isoformat() if last else None,
                "second_opinion": opinion.summary if opinion else None,
            }
        )
    return rows


def report_json(session: Session, *, flight: Flight) -> dict[str, Any]:
    rows = report_rows(session, flight=flight)
    signed = signoffs(session, flight_id=flight.id)
    return {
        "structure": {"kind": flight.structure.kind, "identifier": flight.structure.identifier},
        "flight": {
            "id": flight.id,
            "name": flight.name,
            "status": flight.status,
            "recorded": flight.created_at.isoformat(),
            "frames": flight.frame_count,
            "domain_check": flight.domain_check,
        },
        "inspectors": reviewers(session, flight_id=flight.id),
        "reported_run": flight.reported_run,
        "signoff": (
            {
                "by": signed[-1].signed_by,
                "at": signed[-1].at.isoformat(),
                "statement": signed[-1].statement,
                **signoff_status(session, flight=flight, signoff=signed[-1]),
            }
            if signed
            else None
        ),
        "summary": _summary(rows),
        "findings": rows,
    }


def report_csv(session: Session, *, flight: Flight) -> str:
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in report_rows(session, flight=flight):
        writer.writerow({k: neutralised(v) for k, v in row.items()})
    return out.getvalue()


def report_pdf(session: Session, *, flight: Flight, data_dir: Path) -> bytes:
    from weasyprint import HTML

    data = report_json(session, flight=flight)
    confirmed = [row for row in data["findings"] if row["disposition"] == "confirmed_crack"]
    pages = [_finding_page(session, row, data_dir=data_dir) for row in confirmed]
    html = _templates.get_template("template.html").render(
        report=data,
        pages=pages,
        diagram=_location_diagram(data_dir, flight, data["findings"]),
        dispositions={name: label for name, (label, _) in DISPOSITIONS.items()},
        generated=datetime.now().astimezone(),
    )
    return HTML(string=html).write_pdf()


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    by_status = Counter(row["status"] for row in rows)
    by_severity = Counter(row["severity"] or "unset" for row in rows)
    return {
        "findings": len(rows),
        "by_status": {status: by_status.get(status, 0) for status in STATUSES},
        "by_severity": {severity: by_severity.get(severity, 0) for severity in (*SEVERITIES, "unset")},
    }


def _finding_page(session: Session, row: dict[str, Any], *, data_dir: Path) -> dict[str, Any]:
    finding = session.get_one(Finding, row["id"])
    best = sorted(finding.detections, key=lambda d: -d.confidence)[:CROPS_PER_FINDING]
    crops = [
        {
            "frame": d.frame.index + 1,
            "raw": _data_uri(encode_jpeg(detection_crop(data_dir, d, view="raw"))),
            "enhanced": _data_uri(encode_jpeg(detection_crop(data_dir, d, view="enhanced"))),
        }
        for d in sorted(best, key=lambda d: d.frame.index)
    ]
    opinions = list(
        session.scalars(select(SecondOpinion).where(SecondOpinion.finding_id == finding.id).order_by(SecondOpinion.id))
    )
    return {"row": row, "crops": crops, "opinions": opinions}


def _data_uri(jpeg: bytes) -> str:
    return "data:image/jpeg;base64," + base64.b64encode(jpeg).decode()


def _location_diagram(data_dir: Path, flight: Flight, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The structure seen face-on (its two main axes) with a numbered marker per finding, as SVG coordinates."""
    try:
        points, _ = FlightStore(data_dir, flight.artefact_dir).load_structure()
    except NotFound:  # a flight without its point cloud still gets a diagram of its findings
        points = np.zeros((0, 3))
    positions = np.array([[r["x_m"], r["y_m"], r["z_m"]] for r in rows], float).reshape(-1, 3)
    cloud = np.asarray(points, float).reshape(-1, 3)
    if len(cloud) > DIAGRAM_POINTS:
        cloud = cloud[np.linspace(0, len(cloud) - 1, DIAGRAM_POINTS).astype(int)]
    everything = np.concatenate([cloud, positions]) if len(cloud) + len(positions) else np.zeros((1, 3))
    centre = everything.mean(axis=0)
    _, _, axes = np.linalg.svd(everything - centre, full_matrices=False) if len(everything) >= 3 else (0, 0, np.eye(3))
    plane = axes[:2]
    flat_cloud, flat_findings = (cloud - centre) @ plane.T, (positions - centre) @ plane.T
    both = np.concatenate([flat_cloud, flat_findings]) if len(flat_cloud) + len(flat_findings) else np.zeros((1, 2))
    low, high = both.min(axis=0), both.max(axis=0)
    span = float(max(high - low)) or 1.0
    width, height, pad = 640.0, 420.0, 24.0
    scale = min((width - 2 * pad) / max(high[0] - low[0], 1e-9), (height - 2 * pad) / max(high[1] - low[1], 1e-9))

    def to_svg(uv: np.ndarray) -> list[tuple[float, float]]:
        return [(pad + (u - low[0]) * scale, height - pad - (v - low[1]) * scale) for u, v in uv]

    markers = [
        {"number": r["number"], "status": r["status"], "xy": xy}
        for r, xy in zip(rows, to_svg(flat_findings), strict=False)
    ]
    return {"width": width, "height": height, "cloud": to_svg(flat_cloud), "markers": markers, "span_m": span}
