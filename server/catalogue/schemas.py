"""What the API says about the registered filters and detectors."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field

from iiw.pipelines.registry import Entry


class PipelineEntryOut(BaseModel):
    kind: str = Field(description="'filter', 'detector' or 'frame_policy' (which frames a flight processes).")
    name: str
    summary: str
    params: dict[str, Any] = Field(description="JSON schema of the parameters, with slider step and unit.")
    inputs: list[str] = Field(description="Images it needs besides the frame: ['right'] for a stereo filter.")

    @classmethod
    def of(cls, entry: Entry) -> PipelineEntryOut:
        return cls(
            kind=entry.kind, name=entry.name, summary=entry.summary, params=entry.schema(), inputs=list(entry.inputs)
        )
