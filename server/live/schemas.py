"""The live protocol's messages (docs/live-protocol.md): what a vehicle sends and what the server answers."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.frames import DEPTH_SCALE_RANGE, CameraModel, StereoCalibration, check_position
from iiw.pipelines.geometry.params import DEFAULT_LOCALIZATION

# OpenCV's longest distortion model (k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4 tx ty).
MAX_DISTORTION_COEFFICIENTS = 14


class LiveRightCamera(BaseModel):
    """The right camera of a rectified stereo pair: intrinsics (pixels), OpenCV distortion and baseline (metres,
    along +x)."""

    model_config = ConfigDict(extra="forbid")
    fx: float = Field(gt=0)
    fy: float = Field(gt=0)
    cx: float
    cy: float
    baseline_m: float = Field(gt=0, le=10)
    distortion: list[float] = Field(default_factory=list, max_length=MAX_DISTORTION_COEFFICIENTS)


class LiveCamera(BaseModel):
    """The vehicle's colour camera: intrinsics (pixels), image size, OpenCV distortion and the camera-to-body rig
    (4x4 row-major)."""

    model_config = ConfigDict(extra="forbid")
    fx: float = Field(gt=0)
    fy: float = Field(gt=0)
    cx: float
    cy: float
    width: int = Field(gt=0, le=8192)
    height: int = Field(gt=0, le=8192)
    camera_to_body: list[list[float]] = Field(default_factory=lambda: np.eye(4).tolist())
    distortion: list[float] = Field(default_factory=list, max_length=MAX_DISTORTION_COEFFICIENTS)
    right: LiveRightCamera | None = None

    @field_validator("camera_to_body")
    @classmethod
    def _rigid(cls, value: list[list[float]]) -> list[list[float]]:
        matrix = np.asarray(value, dtype=np.float64)
        if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
            raise ValueError("camera_to_body must be a 4x4 matrix of finite numbers")
        rotation = matrix[:3, :3]
        if not (
            np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-3)
            and np.linalg.det(rotation) > 0
            and np.allclose(matrix[3], [0, 0, 0, 1])
        ):
            raise ValueError("camera_to_body must be a rotation and a translation")
        return value

    def model(self) -> CameraModel:
        right = None
        if self.right is not None:
            right = StereoCalibration(**{**self.right.model_dump(), "distortion": tuple(self.right.distortion)})
        return CameraModel(
            fx=self.fx,
            fy=self.fy,
            cx=self.cx,
            cy=self.cy,
            width=self.width,
            height=self.height,
            depth_scale=1000.0,
            camera_to_body=np.asarray(self.camera_to_body, dtype=np.float64),
            distortion=tuple(self.distortion),
            right=right,
        )


class LivePipeline(BaseModel):
    """The processing: detector with parameters, filter chain and fusion gate, applied to the frames the frame
    policy (FramePolicyParams, pipelines.frame_policy; validated by its registry schema) picks."""

    model_config = ConfigDict(extra="forbid")
    detector: str = "baseline"
    params: dict[str, Any] = Field(default_factory=dict)
    chain: list[dict[str, Any]] = Field(default_factory=list)
    gate_mm: float = Field(DEFAULT_LOCALIZATION.gate_m * 1000.0, gt=0)
    frame_policy: dict[str, Any] = Field(default_factory=dict)


class StartMessage(BaseModel):
    """The first message of a session (text): which flight this is and how to process it."""

    model_config = ConfigDict(extra="forbid")
    type: Literal["start"]
    name: str = Field(min_length=1, max_length=180)
    structure: dict[str, str] = Field(default_factory=lambda: {"kind": "scene", "identifier": "live"})
    camera: LiveCamera
    pipeline: LivePipeline = Field(default_factory=LivePipeline)

    @field_validator("structure")
    @classmethod
    def _structure(cls, value: dict[str, str]) -> dict[str, str]:
        if not all(isinstance(value.get(k), str) and value[k] for k in ("kind", "identifier")):
            raise ValueError("structure needs non-empty 'kind' and 'identifier'")
        return {"kind": value["kind"], "identifier": value["identifier"]}


class ImagePart(BaseModel):
    model_config = ConfigDict(extra="forbid")
    format: Literal["jpeg", "png"]
    bytes: int = Field(gt=0)


class DepthPart(BaseModel):
    """A 16-bit single-channel PNG; metres = value / scale (scale: raw units per metre, 1000 for millimetres)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    format: Literal["png16"] = "png16"
    scale: float = Field(1000.0, ge=DEPTH_SCALE_RANGE[0], le=DEPTH_SCALE_RANGE[1])
    bytes: int = Field(gt=0)


class FrameHeader(BaseModel):
    """The JSON header of one binary frame message; the parts' bytes follow it in the order colour, depth, right."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    timestamp: float
    body_to_world: list[list[float]]
    colour: ImagePart
    depth: DepthPart | None = None
    right: ImagePart | None = None
    sent_at: float | None = None

    @field_validator("body_to_world")
    @classmethod
    def _pose(cls, value: list[list[float]]) -> list[list[float]]:
        matrix = np.asarray(value, dtype=np.float64)
        if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
            raise ValueError("body_to_world must be a 4x4 matrix of finite numbers")
        try:
            check_position("body_to_world's position", matrix[:3, 3])
        except ParameterError as error:
            raise ValueError(str(error)) from None
        return value


class LatencySummary(BaseModel):
    """Latency of a session's processed frames, from a frame's arrival to the commit of its findings (ms)."""

    frames: int
    median_ms: float | None
    p95_ms: float | None

    @classmethod
    def of(cls, latencies_s: Sequence[float]) -> LatencySummary:
        if not latencies_s:
            return cls(frames=0, median_ms=None, p95_ms=None)
        median, p95 = np.percentile(np.asarray(latencies_s) * 1000.0, [50, 95])
        return cls(frames=len(latencies_s), median_ms=round(float(median), 1), p95_ms=round(float(p95), 1))


class LiveStatus(BaseModel):
    """A live flight's state for the console: status, frames stored, frames dropped by back-pressure, frames
    processed and skipped by the frame policy (None for a session its server did not see end) and, while the
    session is open, the latency of its processed frames."""

    flight_id: int
    status: str
    frame_count: int
    dropped_frames: int
    status_detail: str | None
    last_frame_at: str | None
    processed_frames: int | None = None
    skipped_frames: int | None = None
    latency: LatencySummary | None = None
