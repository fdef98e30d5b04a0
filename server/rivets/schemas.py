"""API shapes of rivets: world positions in metres (None where no frame had depth), image positions in pixels."""

from __future__ import annotations

from pydantic import BaseModel

from iiw.server.models import Rivet, RivetSighting


class RivetSightingOut(BaseModel):
    frame_id: int
    u: float
    v: float
    radius_px: float
    x: float | None
    y: float | None
    z: float | None

    @classmethod
    def of(cls, sighting: RivetSighting) -> RivetSightingOut:
        return cls(
            frame_id=sighting.frame_id,
            u=sighting.u,
            v=sighting.v,
            radius_px=sighting.radius_px,
            x=sighting.x,
            y=sighting.y,
            z=sighting.z,
        )


class RivetOut(BaseModel):
    id: int
    flight_id: int
    run_id: int
    x: float | None
    y: float | None
    z: float | None
    observation_count: int
    sightings: list[RivetSightingOut]

    @classmethod
    def of(cls, rivet: Rivet) -> RivetOut:
        return cls(
            id=rivet.id,
            flight_id=rivet.flight_id,
            run_id=rivet.run_id,
            x=rivet.x,
            y=rivet.y,
            z=rivet.z,
            observation_count=rivet.observation_count,
            sightings=[RivetSightingOut.of(s) for s in rivet.sightings],
        )
