"""What the API says about a flight's 3D scene."""

from __future__ import annotations

from pydantic import BaseModel, Field


class SceneOut(BaseModel):
    url: str = Field(description="The scene's viewer, served and proxied by this app (same origin).")
    port: int = Field(
        description="Port of the flight's own viser server (on loopback; it admits only this app's proxy)."
    )


class PickedOut(BaseModel):
    count: int = Field(description="How many markers were clicked so far; the page acts when it grows.")
    finding_id: int | None = Field(description="The finding of the last click; None before any.")
