"""Rendering options of the sample flights: the standoff, the depth sensor's noise and an optional stereo right
camera. The defaults give the documented sample flight, byte for byte."""

from __future__ import annotations

from dataclasses import dataclass

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.sample.noise import DEPTH_NOISE_PER_M2

DEFAULT_STANDOFF_M = 1.0
DEFAULT_FRAME_RATE_HZ = 10.0
# The D455's colour stream at 848x480, or cropped to the 640x480 of the TUM RGB-D layout.
IMAGE_SIZES = ((848, 480), (640, 480))


@dataclass(frozen=True)
class RenderOptions:
    """standoff_m: the camera's mean distance from the panel, metres (0.3-3). depth_noise_per_m2: k of the depth
    noise sigma = k z^2. stereo_baseline_m: when set, each frame also has a right image from a camera this far
    along the colour camera's +x (an ideal rectified rig with the same intrinsics). depth: False leaves depth out
    (a stereo-only recording). frame_rate_hz: the frame clock (1-60; the frames stay spread over the same path,
    so a higher rate is a faster flight). image_size: (width, height), one of IMAGE_SIZES (same focal length,
    the principal point at the centre)."""

    standoff_m: float = DEFAULT_STANDOFF_M
    depth_noise_per_m2: float = DEPTH_NOISE_PER_M2
    stereo_baseline_m: float | None = None
    depth: bool = True
    frame_rate_hz: float = DEFAULT_FRAME_RATE_HZ
    image_size: tuple[int, int] = IMAGE_SIZES[0]

    def __post_init__(self) -> None:
        if not 0.3 <= self.standoff_m <= 3.0:
            raise ParameterError(f"standoff_m must be between 0.3 and 3 metres, not {self.standoff_m!r}")
        if not 0.0 <= self.depth_noise_per_m2 <= 0.1:
            raise ParameterError(f"depth_noise_per_m2 must be between 0 and 0.1, not {self.depth_noise_per_m2!r}")
        if self.stereo_baseline_m is not None and not 0.01 <= self.stereo_baseline_m <= 1.0:
            raise ParameterError(f"stereo_baseline_m must be between 0.01 and 1 metre, not {self.stereo_baseline_m!r}")
        if not self.depth and self.stereo_baseline_m is None:
            raise ParameterError("a flight without depth needs a stereo_baseline_m, or nothing could be located")
        if not 1.0 <= self.frame_rate_hz <= 60.0:
            raise ParameterError(f"frame_rate_hz must be between 1 and 60, not {self.frame_rate_hz!r}")
        if tuple(self.image_size) not in IMAGE_SIZES:
            raise ParameterError(f"image_size must be one of {IMAGE_SIZES}, not {self.image_size!r}")

    def name_suffix(self) -> str:
        """What sets the flight apart from the default one, for its name ('' for the default)."""
        parts = []
        if self.standoff_m != DEFAULT_STANDOFF_M:
            parts.append(f"{self.standoff_m:g}m")
        if self.depth_noise_per_m2 != DEPTH_NOISE_PER_M2:
            parts.append(f"noise{self.depth_noise_per_m2:g}")
        if self.stereo_baseline_m is not None:
            parts.append("stereo" if not self.depth else "rgbd-stereo")
        if self.frame_rate_hz != DEFAULT_FRAME_RATE_HZ:
            parts.append(f"{self.frame_rate_hz:g}hz")
        if tuple(self.image_size) != IMAGE_SIZES[0]:
            parts.append("{}x{}".format(*self.image_size))
        return "".join(f"-{p}" for p in parts)
