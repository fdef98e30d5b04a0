"""What the API says about a flight compared with the structure's earlier flights."""

from __future__ import annotations

from pydantic import BaseModel, Field

from iiw.server.comparison.service import Match


class EarlierFlightOut(BaseModel):
    id: int
    name: str


class MatchOut(BaseModel):
    finding_id: int
    length_mm: float | None
    new: bool = Field(description="True when no earlier flight has a finding within the gate.")
    earlier_flight: str | None
    earlier_finding_id: int | None
    earlier_length_mm: float | None
    growth_mm: float | None = Field(description="Length now minus length then, mm.")
    distance_mm: float | None

    @classmethod
    def of(cls, match: Match) -> MatchOut:
        return cls(
            finding_id=match.finding_id,
            length_mm=match.length_mm,
            new=match.new,
            earlier_flight=match.earlier_flight,
            earlier_finding_id=match.earlier_finding_id,
            earlier_length_mm=match.earlier_length_mm,
            growth_mm=match.growth_mm,
            distance_mm=match.distance_mm,
        )


class ComparisonOut(BaseModel):
    gate_mm: float
    earlier_flights: list[EarlierFlightOut]
    new_count: int
    matched_count: int
    matches: list[MatchOut]
