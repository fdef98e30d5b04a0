"""What the API takes and says about a flight's 3D scene."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from iiw.server.reviews.service import STATUSES
from iiw.server.scene.drawing import MarkerFilter

Status = Literal[STATUSES]  # type: ignore[valid-type]
Kind = Annotated[str, Field(min_length=1, max_length=64)]


class SceneOut(BaseModel):
    url: str = Field(description="The scene's viewer, served and proxied by this app (same origin).")
    port: int = Field(
        description="Port of the flight's own viser server (on loopback; it admits only this app's proxy)."
    )


class PickedOut(BaseModel):
    count: int = Field(description="How many markers and rivets were clicked so far; the page acts when it grows.")
    finding_id: int | None = Field(description="The finding of the last click, when it was a finding's marker.")
    rivet_id: int | None = Field(description="The rivet of the last click, when it was a rivet.")


class SceneFilterIn(BaseModel):
    """Which finding markers your own 3D view shows (the console sends its queue's filter); null: any."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    statuses: list[Status] | None = Field(None, max_length=len(STATUSES))
    kinds: list[Kind] | None = Field(None, max_length=64, description="Finding classes, e.g. 'crack'.")
    min_confidence: float = Field(0.0, ge=0.0, le=1.0)
    min_length_mm: float | None = Field(None, ge=0.0, le=1e6)
    max_length_mm: float | None = Field(None, ge=0.0, le=1e6)
    include_weak: bool = Field(False, description="Also the unreviewed findings below the run's reporting threshold.")

    def marker_filter(self) -> MarkerFilter:
        return MarkerFilter(
            statuses=None if self.statuses is None else frozenset(self.statuses),
            kinds=None if self.kinds is None else frozenset(self.kinds),
            min_confidence=self.min_confidence,
            min_length_mm=self.min_length_mm,
            max_length_mm=self.max_length_mm,
            include_weak=self.include_weak,
        )
