"""A report's rows: one per finding, the same in the PDF's table, the JSON and the CSV.

A row gives the finding's position in the world (metres) and in the structure frame (each axis in its units, with
its 1-sigma), its size with the length's uncertainty, its evidence, its review (disposition, severity, notes, who
reviewed it and when) and when the flight saw it, in seconds from the flight's start. "needs_action" marks the
findings the report gives a page of their own.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from iiw.server.findings.service import list_findings, weak_evidence
from iiw.server.models import Detection, Finding, Flight, Frame, ReviewEvent, SecondOpinion
from iiw.server.reviews.service import DISPOSITIONS
from iiw.server.structures.frame import StructureFrame

ACTION_STATUSES = ("confirmed", "follow-up")
ACTION_SEVERITIES = ("major", "critical")


# A row's columns around the structure frame's (structure_columns), in the order rows and the CSV give them.
COLUMNS_BEFORE_FRAME = ("id", "kind", "status", "needs_action", "not_found_again_in_run", "x_m", "y_m", "z_m")
COLUMNS_AFTER_FRAME = (
    "length_mm",
    "length_sigma_mm",
    "width_max_mm",
    "width_mean_mm",
    "confidence",
    "observations",
    "frames_in_view",
    "frames_detected",
    "weak_evidence",
    "first_seen_s",
    "last_seen_s",
    "disposition",
    "disposition_label",
    "severity",
    "notes",
    "reviewed_by",
    "reviewed_at",
    "second_opinion",
)


def row_columns(frame: StructureFrame) -> list[str]:
    """Every column of a row, in order."""
    return [*COLUMNS_BEFORE_FRAME, *structure_columns(frame), *COLUMNS_AFTER_FRAME]


def needs_action(finding: Finding) -> bool:
    """Confirmed, sent for NDI follow-up, or of major or critical severity whatever its disposition."""
    return finding.status in ACTION_STATUSES or finding.severity in ACTION_SEVERITIES


def structure_columns(frame: StructureFrame) -> list[str]:
    """The columns a frame's coordinates take in a row: each axis' value, then its 1-sigma."""
    return [column for axis in frame.axes for column in (axis.column, axis.sigma_column)]


def flight_times(session: Session, *, flight: Flight) -> tuple[float | None, float | None]:
    """The flight's first and last frames' timestamps (seconds on the recording's clock), None without frames."""
    first, last = session.execute(
        select(func.min(Frame.timestamp), func.max(Frame.timestamp)).where(Frame.flight_id == flight.id)
    ).one()
    return first, last


def report_rows(session: Session, *, flight: Flight, frame: StructureFrame) -> list[dict[str, Any]]:
    """One row per finding of the flight, by id (list_findings: those its reported run reports and those an
    inspector reviewed). The table's "No." is the id."""
    start = flight_times(session, flight=flight)[0] or 0.0
    rows = []
    for finding in list_findings(session, flight_id=flight.id, sort="id"):
        last = session.scalars(
            select(ReviewEvent).where(ReviewEvent.finding_id == finding.id).order_by(ReviewEvent.id.desc()).limit(1)
        ).first()
        opinion = session.scalars(
            select(SecondOpinion)
            .where(SecondOpinion.finding_id == finding.id)
            .order_by(SecondOpinion.id.desc())
            .limit(1)
        ).first()
        seen = session.execute(
            select(func.min(Frame.timestamp), func.max(Frame.timestamp))
            .join(Detection, Detection.frame_id == Frame.id)
            .where(Detection.id.in_([d.id for d in finding.detections]))
        ).one()
        evidence = finding.evidence or {}
        rows.append(
            {
                "id": finding.id,
                "kind": finding.kind,
                "status": finding.status,
                "needs_action": needs_action(finding),
                "not_found_again_in_run": finding.not_found_again_in,
                "x_m": round(finding.x, 5),
                "y_m": round(finding.y, 5),
                "z_m": round(finding.z, 5),
                **_structure_position(finding, frame),
                "length_mm": _rounded(finding.length_mm, 1),
                "length_sigma_mm": _rounded(finding.length_sigma_mm, 1),
                "width_max_mm": _rounded(finding.width_max_mm, 2),
                "width_mean_mm": _rounded(finding.width_mean_mm, 2),
                "confidence": round(finding.confidence, 4),
                "observations": finding.observation_count,
                "frames_in_view": evidence.get("frames_in_view"),
                "frames_detected": evidence.get("frames_detected"),
                "weak_evidence": weak_evidence(finding),
                "first_seen_s": None if seen[0] is None else round(seen[0] - start, 2),
                "last_seen_s": None if seen[1] is None else round(seen[1] - start, 2),
                "disposition": finding.disposition,
                "disposition_label": DISPOSITIONS[finding.disposition][0] if finding.disposition else None,
                "severity": finding.severity,
                "notes": finding.notes,
                "reviewed_by": last.actor if last else None,
                "reviewed_at": last.at.isoformat() if last else None,
                "second_opinion": opinion.summary if opinion else None,
            }
        )
    return rows


def _structure_position(finding: Finding, frame: StructureFrame) -> dict[str, float | None]:
    """The finding's value along each axis of the frame and its 1-sigma (None without a covariance)."""
    values = frame.values(frame.offsets_m(np.array([[finding.x, finding.y, finding.z]])))[0]
    sigmas = None if finding.covariance is None else frame.sigmas(np.array(finding.covariance, float))
    position: dict[str, float | None] = {}
    for k, axis in enumerate(frame.axes):
        digits = 3 if axis.unit in ("count", "m") else 2 if axis.unit == "in" else 1
        position[axis.column] = round(float(values[k]), digits)
        position[axis.sigma_column] = None if sigmas is None else round(float(sigmas[k]), digits + 1)
    return position


def _rounded(value: float | None, digits: int) -> float | None:
    return None if value is None else round(value, digits)
