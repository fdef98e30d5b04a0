"""What the API says about frames and their detections."""

from __future__ import annotations

from pydantic import BaseModel, Field

from iiw.server.frames.service import FrameDetection


class FrameOut(BaseModel):
    index: int
    timestamp: float = Field(description="Seconds.")
    position: list[float] | None = Field(description="Camera position in the world, metres; None without a camera.")
    detection_count: int


class DetectionOut(BaseModel):
    id: int
    finding_id: int | None = Field(description="The finding it was fused into; None if it was not fused.")
    detector: str
    kind: str
    confidence: float
    bbox: tuple[int, int, int, int] = Field(description="x0, y0, x1, y1 in pixels, x1 and y1 exclusive.")
    position: list[float] | None = Field(description="World position, metres; None where depth was missing.")
    depth_m: float | None
    length_mm: float | None
    truncated: bool = Field(description="True when the defect runs off the image, so its length is a lower bound.")

    @classmethod
    def of(cls, item: FrameDetection) -> DetectionOut:
        d = item.detection
        located = d.x is not None and d.y is not None and d.z is not None
        return cls(
            id=d.id,
            finding_id=item.finding_id,
            detector=d.detector,
            kind=d.kind,
            confidence=d.confidence,
            bbox=(d.x0, d.y0, d.x1, d.y1),
            position=[d.x, d.y, d.z] if located else None,
            depth_m=d.depth_m,
            length_mm=d.length_mm,
            truncated=d.truncated,
        )
