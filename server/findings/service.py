"""Reading a flight's findings and exporting them (JSON or CSV) for the CLI and the API alike."""

from __future__ import annotations

import io
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from sqlalchemy import func, or_, select
from sqlalchemy.orm import Session

from iiw.pipelines.geometry.params import DEFAULT_LOCALIZATION
from iiw.server.errors import NotFound
from iiw.server.exports import CsvRows
from iiw.server.models import Finding, Flight, ProcessingRun
from iiw.server.runs.service import get_run, reported_run_id

EXPORT_COLUMNS = (
    "id",
    "kind",
    "x",
    "y",
    "z",
    "confidence",
    "observations",
    "length_mm",
    "length_sigma_mm",
    "status",
    "sigma_x_mm",
    "sigma_y_mm",
    "sigma_z_mm",
    "width_max_mm",
    "width_mean_mm",
    "detector_confidence",
    "weak_evidence",
    "frames_in_view",
    "frames_detected",
)


SortKey = Literal["confidence", "length", "id", "kind", "status"]
# Most severe first: high confidence, long cracks (unmeasured ones last); ids in the order they were found.
_ORDER = {
    "confidence": (Finding.confidence.desc(), Finding.id),
    "length": (Finding.length_mm.is_(None), Finding.length_mm.desc(), Finding.id),
    "id": (Finding.id,),
    "kind": (Finding.kind, Finding.confidence.desc(), Finding.id),
    "status": (Finding.status, Finding.confidence.desc(), Finding.id),
}


@dataclass(frozen=True)
class FindingFilter:
    """Which findings a triage queue shows; an empty tuple or None means no limit on that property."""

    min_confidence: float | None = None
    kinds: tuple[str, ...] = ()
    statuses: tuple[str, ...] = ()
    min_length_mm: float | None = None
    max_length_mm: float | None = None

    def conditions(self) -> list:
        found = []
        if self.min_confidence is not None:
            found.append(Finding.confidence >= self.min_confidence)
        if self.kinds:
            found.append(Finding.kind.in_(self.kinds))
        if self.statuses:
            found.append(Finding.status.in_(self.statuses))
        if self.min_length_mm is not None:
            found.append(Finding.length_mm >= self.min_length_mm)
        if self.max_length_mm is not None:
            found.append(Finding.length_mm <= self.max_length_mm)
        return found


def report_threshold(run: ProcessingRun) -> float:
    """The run's reporting threshold: the calibrated confidence a finding needs to be reported
    (LocalizationParams.report_threshold, stored with the run's pipeline; the default for a run stored without)."""
    params = ((run.pipeline or {}).get("localization") or {}).get("params") or {}
    return float(params.get("report_threshold", DEFAULT_LOCALIZATION.report_threshold))


def weak_evidence(finding: Finding) -> bool:
    """Whether the finding's calibrated confidence is below its run's reporting threshold."""
    return finding.confidence < report_threshold(finding.run)


def list_findings(
    session: Session,
    *,
    flight_id: int,
    sort: SortKey = "confidence",
    run: int | None = None,
    where: FindingFilter | None = None,
    include_weak: bool = False,
) -> list[Finding]:
    """The findings of run number `run` of a flight (default: its reported run; none while it has none), in the
    order `sort` names (default: most confident first), limited to those `where` lets through.

    The reported run's list also holds the findings of earlier reported runs that it did not find again
    (Finding.not_found_again_in), with their reviews. Only the findings the run reports (calibrated confidence at
    or above its reporting threshold) and those an inspector has reviewed, unless include_weak: a weak finding is
    kept, and once reviewed, listed with its review. A finding a live session merged away is never listed.
    """
    conditions = _listed(session, flight_id=flight_id, run=run, where=where, include_weak=include_weak)
    return list(session.scalars(select(Finding).where(*conditions).order_by(*_ORDER[sort])))


@dataclass(frozen=True)
class FindingsPage:
    """One page of a findings list: its `findings`, and `total`, how many the whole list holds."""

    findings: list[Finding]
    total: int


def findings_page(
    session: Session,
    *,
    flight_id: int,
    limit: int,
    offset: int = 0,
    sort: SortKey = "confidence",
    run: int | None = None,
    where: FindingFilter | None = None,
    include_weak: bool = False,
) -> FindingsPage:
    """At most `limit` findings of list_findings' list (same arguments), from place `offset` on, with the list's
    length. Every order ends on the finding id, so pages taken one after another neither repeat nor skip one."""
    conditions = _listed(session, flight_id=flight_id, run=run, where=where, include_weak=include_weak)
    total = session.scalar(select(func.count(Finding.id)).where(*conditions)) or 0
    query = select(Finding).where(*conditions).order_by(*_ORDER[sort]).limit(limit).offset(offset)
    return FindingsPage(findings=list(session.scalars(query)), total=total)


def _listed(
    session: Session, *, flight_id: int, run: int | None, where: FindingFilter | None, include_weak: bool
) -> list:
    """The conditions that pick list_findings' findings."""
    flight = session.get(Flight, flight_id)
    if flight is None:
        raise NotFound(f"no flight with id {flight_id}")
    if run is None:
        run_id = reported_run_id(session, flight_id=flight_id)
    else:
        run_id = get_run(session, flight_id=flight_id, number=run).id
    listed = Finding.run_id == run_id
    if run is None or run == flight.reported_run:
        listed = or_(listed, Finding.not_found_again_in == flight.reported_run) if run_id is not None else listed
    conditions = [Finding.flight_id == flight_id, listed, Finding.archived_at.is_(None)]
    conditions += where.conditions() if where else []
    if not include_weak and run_id is not None:
        threshold = report_threshold(session.get_one(ProcessingRun, run_id))
        conditions.append(or_(Finding.confidence >= threshold, Finding.disposition.is_not(None)))
    return conditions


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
        "detector_confidence": _rounded(finding.detector_confidence, 4),
        "weak_evidence": weak_evidence(finding),
        "evidence": finding.evidence,
        "observations": finding.observation_count,
        "length_mm": None if finding.length_mm is None else round(finding.length_mm, 1),
        "length_sigma_mm": _rounded(finding.length_sigma_mm, 2),
        "status": finding.status,
        "position_sigma_mm": position_sigma_mm(finding),
        "width_max_mm": _rounded(finding.width_max_mm, 2),
        "width_mean_mm": _rounded(finding.width_mean_mm, 2),
    }


def position_sigma_mm(finding: Finding) -> list[float] | None:
    """Standard deviations of x, y, z in millimetres (the covariance's diagonal, rooted); None without one
    (the ACIS method gives none)."""
    if finding.covariance is None:
        return None
    return [float(np.sqrt(max(finding.covariance[k][k], 0.0)) * 1000.0) for k in range(3)]


def _rounded(value: float | None, digits: int) -> float | None:
    return None if value is None else round(value, digits)


def export_json(session: Session, *, flight: Flight, include_weak: bool = False) -> dict[str, Any]:
    """The flight's findings (list_findings: the reported ones, or every one with include_weak)."""
    findings = list_findings(session, flight_id=flight.id, include_weak=include_weak)
    return {
        "flight": {"id": flight.id, "name": flight.name, "status": flight.status},
        "findings": [finding_record(f) for f in findings],
    }


def export_csv(session: Session, *, flight: Flight, include_weak: bool = False) -> str:
    out = io.StringIO()
    writer = CsvRows(out)
    writer.writerow(EXPORT_COLUMNS)
    for record in export_json(session, flight=flight, include_weak=include_weak)["findings"]:
        x, y, z = record["position"]
        sigmas = record["position_sigma_mm"] or [None] * 3
        evidence = record["evidence"] or {}
        writer.writerow(
            [
                record["id"],
                record["kind"],
                x,
                y,
                z,
                record["confidence"],
                record["observations"],
                record["length_mm"],
                record["length_sigma_mm"],
                record["status"],
                *(None if v is None else round(v, 2) for v in sigmas),
                record["width_max_mm"],
                record["width_mean_mm"],
                record["detector_confidence"],
                record["weak_evidence"],
                evidence.get("frames_in_view"),
                evidence.get("frames_detected"),
            ]
        )
    return out.getvalue()
