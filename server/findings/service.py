"""Reading a flight's findings and exporting them (JSON or CSV) for the CLI and the API alike."""
from __future__ import annotations

import csv
import io
from typing import Any, Literal

from sqlalchemy import select
from sqlalchemy.orm import Session

from server.errors import NotFound
from server.models import Finding, Flight

EXPORT_COLUMNS = ("id", "kind", "x", "y", "z", "confidence", "observations", "length_mm", "status")


SortKey = Literal["confidence", "length", "id"]
# Most severe first: high confidence, long cracks (unmeasured ones last); ids in the order they were found.
_ORDER = {
    "confidence": (Finding.confidence.desc(), Finding.id),
    "length": (Finding.length_mm.is_(None), Finding.length_mm.desc(), Finding.id),
    "id": (Finding.id,),
}


def list_findings(session: Session, *, flight_id: int, sort: SortKey = "confidence") -> list[Finding]:
    """A flight's findings in the order `sort` names (default: most confident first)."""
    query = select(Finding).where(Finding.flight_id == flight_id).order_by(*_ORDER[sort])
    return list(session.scalars(query))


def get_finding(session: Session, *, finding_id: int) -> Finding:
    finding = session.get(Finding, finding_id)
    if finding is None:
        raise NotFound(f"no finding with id {finding_id}")
    return finding


def finding_record(finding: Finding) -> dict[str, Any]:
    """The export form of one finding: position in metres in the world frame of the input poses."""
    return {
        "id": finding.id,
        "kind": finding.kind,
        "position": [round(v, 5) for v in (finding.x, finding.y, finding.z)],  # 0.01 mm is well below any error
        "confidence": round(finding.confidence, 4),
        "observations": finding.observation_count,
        "length_mm": None if finding.length_mm is None else round(finding.length_mm, 1),
        "status": finding.status,
    }


def export_json(session: Session, *, flight: Flight) -> dict[str, Any]:
    findings = list_findings(session, flight_id=flight.id)
    return {
        "flight": {"id": flight.id, "name": flight.name, "status": flight.status},
        "findings": [finding_record(f) for f in findings],
    }


def export_csv(session: Session, *, flight: Flight) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(EXPORT_COLUMNS)
    for record in export_json(session, flight=flight)["findings"]:
        x, y, z = record["position"]
        writer.writerow([record["id"], record["kind"], x, y, z, record["confidence"],
                         record["observations"], record["length_mm"], record["status"]])
    return out.getvalue()
