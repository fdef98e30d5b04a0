"""What POST /api/uploads answers."""

from __future__ import annotations

from pydantic import BaseModel


class UploadedFlight(BaseModel):
    flight_id: int
    name: str
    frame_count: int
    upload_bytes: int
