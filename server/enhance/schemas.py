"""What the preview and default-chain endpoints accept and answer."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from iiw.server.runs.schemas import ChainStep


class DetectorChoice(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(description="A registered detector, run on the enhanced image.")
    params: dict[str, Any] = Field(default_factory=dict)


class PreviewRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    chain: list[ChainStep] = Field(default_factory=list, description="Filters in order; empty: the frame as stored.")
    format: Literal["jpeg", "png"] = "jpeg"
    detector: DetectorChoice | None = Field(None, description="Draw this detector's detections on the result.")


class ChainBody(BaseModel):
    model_config = ConfigDict(extra="forbid")

    chain: list[ChainStep] = Field(description="Filters in order, as GET /api/pipelines lists them.")


class ChainOut(BaseModel):
    chain: list[dict[str, Any]] = Field(description="The flight's default chain, every parameter explicit.")
