"""What the API says about frames and their detections."""

from __future__ import annotations

from pydantic import BaseModel, Field

from iiw.server.frames.service import FrameDetection, FrameTimeline


class FrameOut(BaseModel):
    index: int
    timestamp: float = Field(description="Seconds.")
    position: list[float] | None = Field(description="Camera position in the world, metres; None without a camera.")
    detection_count: int


class TimelineBinOut(BaseModel):
    first: int = Field(description="Place (0-based, among the flight's stored frames in order) of its first frame.")
    last: int = Field(description="Place of its last frame (inclusive).")
    detections: int = Field(description="Detections of the reported run in its frames.")
    peak: int = Field(description="The most detections in one of its frames.")


class FrameTimelineOut(BaseModel):
    """A flight's frames in brief, for a timeline of any length: no record per frame (those come a page at a
    time from the frame list)."""

    count: int = Field(description="Frames stored.")
    index_ranges: list[tuple[int, int]] = Field(
        description="[first, last] recording indices (inclusive) of each run of consecutive stored frames, in order."
    )
    first_timestamp: float | None = Field(description="Seconds, the first frame's; None without frames.")
    last_timestamp: float | None = Field(description="Seconds, the last frame's.")
    bins: list[TimelineBinOut] = Field(
        description="Consecutive stretches of frames covering them all in order, at most as many as asked for "
        "(one per frame when there are no more)."
    )

    @classmethod
    def of(cls, timeline: FrameTimeline) -> FrameTimelineOut:
        return cls(
            count=timeline.count,
            index_ranges=timeline.index_ranges,
            first_timestamp=timeline.first_timestamp,
            last_timestamp=timeline.last_timestamp,
            bins=[
                TimelineBinOut(first=first, last=last, detections=detections, peak=peak)
                for first, last, detections, peak in timeline.bins
            ],
        )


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
