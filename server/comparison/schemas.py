"""What the API says about a flight compared with an earlier flight of the same structure."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field

from iiw.server.comparison.service import Change, ComparisonRow, FlightComparison
from iiw.server.findings.schemas import FindingOut
from iiw.server.models import Flight


class ComparedFlightOut(BaseModel):
    id: int
    name: str
    created_at: datetime

    @classmethod
    def of(cls, flight: Flight) -> ComparedFlightOut:
        return cls(id=flight.id, name=flight.name, created_at=flight.created_at)


class ComparisonRowOut(BaseModel):
    change: Change = Field(
        description="'found again': an earlier finding and this flight's finding of the same crack; 'not found "
        "again': an earlier finding this flight lacks; 'new since': this flight's finding no earlier one matches."
    )
    earlier: FindingOut | None = Field(
        description="The earlier flight's finding, with its id, disposition, severity and notes; null: new since."
    )
    later: FindingOut | None = Field(description="This flight's finding; null: not found again.")
    distance_mm: float | None = Field(None, description="Between the two findings' positions.")
    growth_mm: float | None = Field(None, description="Length now minus length then; null unless both are known.")
    growth_sigma_mm: float | None = Field(
        None,
        description="1-sigma of the growth, sqrt(s1^2 + s2^2) from both lengths' uncertainties; null when either "
        "is unknown.",
    )
    significant_growth: bool = Field(False, description="The growth exceeds two sigma.")

    @classmethod
    def of(cls, row: ComparisonRow) -> ComparisonRowOut:
        growth = row.growth
        return cls(
            change=row.change,
            earlier=None if row.earlier is None else FindingOut.of(row.earlier),
            later=None if row.later is None else FindingOut.of(row.later),
            distance_mm=None if row.distance_m is None else row.distance_m * 1000.0,
            growth_mm=None if growth is None else growth.mm,
            growth_sigma_mm=None if growth is None else growth.sigma_mm,
            significant_growth=growth is not None and growth.significant,
        )


class ComparisonOut(BaseModel):
    gate_mm: float = Field(description="Findings match within this distance (positions and crack lines).")
    earlier_flight: ComparedFlightOut | None = Field(
        description="The flight compared with; null when the structure has no earlier complete flight."
    )
    earlier_flights: list[ComparedFlightOut] = Field(description="Every earlier flight of the structure, latest first.")
    found_again_count: int
    not_found_again_count: int
    new_count: int
    significant_growth_count: int
    rows: list[ComparisonRowOut] = Field(
        description="The earlier flight's findings in id order (found again or not), then the new ones."
    )

    @classmethod
    def of(cls, comparison: FlightComparison) -> ComparisonOut:
        rows = [ComparisonRowOut.of(row) for row in comparison.rows]
        return cls(
            gate_mm=comparison.gate_m * 1000.0,
            earlier_flight=None if comparison.earlier is None else ComparedFlightOut.of(comparison.earlier),
            earlier_flights=[ComparedFlightOut.of(f) for f in comparison.candidates],
            found_again_count=comparison.count("found again"),
            not_found_again_count=comparison.count("not found again"),
            new_count=comparison.count("new since"),
            significant_growth_count=sum(row.significant_growth for row in rows),
            rows=rows,
        )
