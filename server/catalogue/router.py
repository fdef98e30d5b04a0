"""GET /api/pipelines: the filters and detectors a flight can be processed with."""

from __future__ import annotations

from fastapi import APIRouter

from iiw.pipelines.registry import entries
from iiw.server.catalogue.schemas import PipelineEntryOut

router = APIRouter(prefix="/api/pipelines", tags=["pipelines"])


@router.get("", response_model=list[PipelineEntryOut], summary="Registered filters and detectors")
def pipelines() -> list[PipelineEntryOut]:
    return [PipelineEntryOut.of(entry) for entry in entries()]
