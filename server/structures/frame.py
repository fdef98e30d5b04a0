"""A structure's own frame: an origin and three named axes in a flight's world, the coordinates a maintenance
report gives positions in (station, stringer and buttline or waterline on an aircraft; x, y, z on a bridge).

A value along an axis is `at_origin + d / unit_m`, where d is the distance in metres from the origin along the axis'
direction: inches for a station (STA 540 at the origin), a pitch for a counted axis (stringer 10 at the origin,
one stringer every 200 mm). The frame is defined in a small JSON file per structure (`parse_frame_file`), validated
by `StructureFrame`, and stored with the flight whose world its origin and axes are given in.
"""

from __future__ import annotations

import json
import math
from typing import Literal, get_args

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from iiw.server.errors import BadInput

MAX_FRAME_FILE_BYTES = 16 * 1024
# Axes may be off square by this much (about 1 degree): a frame measured by hand is never exact.
MAX_AXIS_COSINE = 0.0175
METRES_PER_UNIT = {"in": 0.0254, "mm": 0.001, "m": 1.0}
WorldVector = tuple[float, float, float]
AxisUnit = Literal["in", "mm", "m", "count"]
# Text that prints: no control characters (PostgreSQL refuses NUL in JSON text, and none belongs in a report).
PRINTABLE = r"^[^\x00-\x1f\x7f]*$"
AXIS_UNITS: tuple[str, ...] = get_args(AxisUnit)


def _finite(vector: WorldVector, *, bound: float, what: str) -> WorldVector:
    if not all(math.isfinite(v) and abs(v) <= bound for v in vector):
        raise ValueError(f"{what} must be three finite numbers within ±{bound:g}")
    return vector


class FrameAxis(BaseModel):
    """One axis of a structure frame."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(pattern=r"^[a-z][a-z0-9_]{0,29}$", description="Its name in exports: station, stringer, x.")
    label: str = Field(
        min_length=1, max_length=12, pattern=PRINTABLE, description="How the report writes it: STA, S, BL, WL, X."
    )
    direction: WorldVector = Field(description="The way its values grow, in the flight's world (any length).")
    unit: AxisUnit = Field(description="A length unit, or count: numbered every pitch_mm.")
    pitch_mm: float | None = Field(None, ge=1, le=10_000, description="mm between consecutive numbers (count).")
    at_origin: float = Field(0.0, ge=-1e6, le=1e6, description="The axis' value at the frame's origin.")

    @field_validator("direction")
    @classmethod
    def _unit_direction(cls, direction: WorldVector) -> WorldVector:
        _finite(direction, bound=1e6, what="direction")
        norm = math.sqrt(sum(v * v for v in direction))
        if norm < 1e-9:
            raise ValueError("direction must not be the zero vector")
        return (direction[0] / norm, direction[1] / norm, direction[2] / norm)

    @model_validator(mode="after")
    def _pitch_for_counts(self) -> FrameAxis:
        if (self.unit == "count") != (self.pitch_mm is not None):
            raise ValueError(f"axis {self.name!r}: pitch_mm is given for a counted axis (unit count) and only then")
        return self

    @property
    def unit_m(self) -> float:
        """Metres per unit along the axis."""
        return self.pitch_mm / 1000.0 if self.pitch_mm is not None else METRES_PER_UNIT[self.unit]

    @property
    def column(self) -> str:
        """Its column in the report's exports: structure_station_in, structure_stringer."""
        return f"structure_{self.name}" if self.unit == "count" else f"structure_{self.name}_{self.unit}"

    @property
    def sigma_column(self) -> str:
        """The column of a position's 1-sigma along it: structure_station_sigma_in, structure_stringer_sigma."""
        return f"structure_{self.name}_sigma" + ("" if self.unit == "count" else f"_{self.unit}")


class StructureFrame(BaseModel):
    """An origin and three square axes in a flight's world (metres)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["aircraft", "generic"] = "generic"
    description: str = Field(
        "", max_length=200, pattern=PRINTABLE, description="Where it comes from: the SRM's datum, a survey."
    )
    origin: WorldVector = Field(description="The frame's origin in the flight's world, metres.")
    axes: tuple[FrameAxis, FrameAxis, FrameAxis]

    @field_validator("origin")
    @classmethod
    def _finite_origin(cls, origin: WorldVector) -> WorldVector:
        return _finite(origin, bound=1e4, what="origin")

    @model_validator(mode="after")
    def _distinct_square_axes(self) -> StructureFrame:
        names = [axis.name for axis in self.axes]
        if len(set(names)) != 3:
            raise ValueError(f"the axes need three different names, not {', '.join(names)}")
        directions = self.directions
        for i, j in ((0, 1), (0, 2), (1, 2)):
            cosine = abs(float(directions[i] @ directions[j]))
            if cosine > MAX_AXIS_COSINE:
                angle = math.degrees(math.acos(min(1.0, cosine)))
                raise ValueError(f"axes {names[i]!r} and {names[j]!r} are {angle:.1f}° apart, not square (90°)")
        return self

    @property
    def directions(self) -> np.ndarray:
        """(3, 3): each axis' unit direction in the world, one per row."""
        return np.array([axis.direction for axis in self.axes], float)

    def offsets_m(self, world: np.ndarray) -> np.ndarray:
        """(N, 3) world points, metres -> (N, 3) distances in metres from the origin along each axis."""
        return (np.asarray(world, float).reshape(-1, 3) - np.array(self.origin)) @ self.directions.T

    def values(self, offsets_m: np.ndarray) -> np.ndarray:
        """(N, 3) offsets along the axes, metres -> (N, 3) axis values in their units."""
        units = np.array([axis.unit_m for axis in self.axes])
        at_origin = np.array([axis.at_origin for axis in self.axes])
        return at_origin + np.asarray(offsets_m, float).reshape(-1, 3) / units

    def sigmas(self, covariance: np.ndarray) -> np.ndarray:
        """(3, 3) world covariance, m^2 -> (3,) 1-sigma along each axis, in its units."""
        along = self.directions @ np.asarray(covariance, float) @ self.directions.T
        return np.sqrt(np.clip(np.diag(along), 0.0, None)) / np.array([axis.unit_m for axis in self.axes])


# Without a frame of its own a flight reports in its world frame, named as such.
WORLD_FRAME = StructureFrame(
    kind="generic",
    description="the flight's world frame (no structure frame defined)",
    origin=(0.0, 0.0, 0.0),
    axes=(
        FrameAxis(name="x", label="X", direction=(1.0, 0.0, 0.0), unit="m"),
        FrameAxis(name="y", label="Y", direction=(0.0, 1.0, 0.0), unit="m"),
        FrameAxis(name="z", label="Z", direction=(0.0, 0.0, 1.0), unit="m"),
    ),
)


def frame_of(stored: dict | None) -> StructureFrame | None:
    """A flight's stored frame (Flight.structure_frame), None when it has none."""
    return None if stored is None else StructureFrame.model_validate(stored)


def parse_frame_file(data: bytes, *, name: str) -> StructureFrame:
    """A structure frame file's JSON bytes -> the frame; BadInput naming `name` and what is wrong otherwise."""
    if len(data) > MAX_FRAME_FILE_BYTES:
        raise BadInput(f"{name}: a structure frame file is at most {MAX_FRAME_FILE_BYTES} bytes, this has {len(data)}")
    try:
        loaded = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise BadInput(f"{name}: not readable as JSON: {error}") from None
    try:
        return StructureFrame.model_validate(loaded)
    except ValidationError as error:
        raise BadInput(f"{name}: {validation_message(error)}") from None


def validation_message(error: ValidationError) -> str:
    """A pydantic error as one line: each problem with where it is."""
    return "; ".join(
        f"{'.'.join(str(part) for part in problem['loc']) or 'the file'}: {problem['msg']}"
        for problem in error.errors()
    )
