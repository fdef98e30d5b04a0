"""Creating and looking up flights. Ingest lives in server.flights.ingest, live sessions in server.live."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from iiw.pipelines.flight import FlightPipeline
from iiw.pipelines.frames import CameraModel
from iiw.server.errors import NotFound
from iiw.server.flights.cameras import camera_row
from iiw.server.models import Flight, ProcessingRun, Structure, utcnow


def create_flight(
    session: Session,
    *,
    name: str,
    structure: dict[str, str],
    camera: CameraModel,
    pipeline: FlightPipeline,
    source_path: str,
    source_format: str,
    status: str,
    artefact_dir: str,
    frame_count: int,
    fingerprint: str | None = None,
) -> tuple[Flight, ProcessingRun]:
    """Add a new flight (named `name`, or `name (2)`... when that is taken) of the structure described by
    `structure` ({"kind", "identifier"}, created when new), its whole camera and its running run 1, which will
    apply `pipeline` to `frame_count` frames. Returns both, unflushed."""
    provenance = pipeline.provenance()
    flight = Flight(
        name=_unique_name(session, name),
        structure=_structure(session, structure),
        source_path=source_path,
        source_format=source_format,
        status=status,
        created_at=utcnow(),
        artefact_dir=artefact_dir,
        pipeline=provenance,
        fusion_gate_m=pipeline.localization.gate_m,
        camera=camera_row(camera),
        frame_count=0,
        source_fingerprint=fingerprint,
    )
    run = ProcessingRun(
        number=1, status="running", pipeline=provenance, frame_count=frame_count, created_at=flight.created_at
    )
    flight.runs.append(run)
    session.add(flight)
    return flight, run


def _structure(session: Session, description: dict[str, str]) -> Structure:
    kind, identifier = description["kind"], description["identifier"]
    existing = session.scalar(select(Structure).where(Structure.kind == kind, Structure.identifier == identifier))
    return existing or Structure(kind=kind, identifier=identifier)


def _unique_name(session: Session, wanted: str) -> str:
    """`wanted`, or `wanted (2)`, `wanted (3)`... when a flight of that name exists already."""
    taken = set(session.scalars(select(Flight.name).where(Flight.name.startswith(wanted))))
    if wanted not in taken:
        return wanted
    n = 2
    while f"{wanted} ({n})" in taken:
        n += 1
    return f"{wanted} ({n})"


def list_flights(session: Session) -> list[Flight]:
    """Every flight, newest first."""
    return list(session.scalars(select(Flight).order_by(Flight.id.desc())))


def get_flight(session: Session, ref: int | str) -> Flight:
    """The flight with id `ref` (an int or a string of digits) or, failing that, the name `ref`."""
    flight = None
    # str.isdigit also accepts superscripts and other scripts' digits, which int() refuses.
    if isinstance(ref, int) or (str(ref).isascii() and str(ref).isdigit()):
        flight = session.get(Flight, int(ref))
    if flight is None:
        flight = session.scalar(select(Flight).where(Flight.name == str(ref)))
    if flight is None:
        raise NotFound(f"no flight with id or name {str(ref)!r}")
    return flight
