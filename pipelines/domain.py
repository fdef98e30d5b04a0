"""Whether a recording looks like what the detectors were built for: one structure's skin filling the view.

The rule is geometric. A frame "shows one surface" when most of its depth lies on one smooth surface, fitted as
a quadric z = f(x, y) over the camera-frame points (so a curved fuselage or a wing still counts), refitted twice
on its inliers so a strip of background does not drag the fit away. A point is an inlier within
INLIER_TOLERANCE of its depth plus INLIER_FLOOR_M (the sensor's noise grows with depth). A recording is in domain
when at least IN_DOMAIN_FRACTION of its checked frames show one surface.

Measured on IIW's synthetic panel flights (docs: `iiw sample-flight`, plain and randomised): 98-100 % of the
points of every frame are inliers. On the TUM RGB-D office recordings (fr1 desk, fr3 cabinet: a desk, a keyboard,
a cabinet in a room) 2-14 %: no frame comes near the threshold, so the rule does not hinge on its exact value.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

SAMPLE_STEP_PX = 8  # every 8th pixel in each direction: ~6000 points of a 848x480 frame, plenty for 6 coefficients
MIN_POINTS = 200  # fewer valid depth pixels than this and the frame says nothing
INLIER_TOLERANCE = 0.01  # of the point's depth
INLIER_FLOOR_M = 0.005
SURFACE_INLIERS = 0.8  # a frame shows one surface when this fraction of its points lie on the fit
IN_DOMAIN_FRACTION = 0.5
REFITS = 2


@dataclass(frozen=True)
class SurfaceFit:
    """One frame against one smooth surface: how many depth points were used and the fraction on the surface."""

    points: int
    inlier_fraction: float

    @property
    def on_surface(self) -> bool:
        return self.points >= MIN_POINTS and self.inlier_fraction >= SURFACE_INLIERS


@dataclass(frozen=True)
class DomainCheck:
    """The recording's verdict: in_domain is None when no frame had depth to judge by."""

    in_domain: bool | None
    frames_checked: int
    frames_on_surface: int

    def record(self) -> dict[str, Any]:
        """A JSON-ready description, with the rule it applied, for the flight's record and its report."""
        rule = (
            f"a frame shows one surface when {SURFACE_INLIERS:.0%} of its depth lies within "
            f"{INLIER_TOLERANCE:.0%} + {INLIER_FLOOR_M * 1000:.0f} mm of one smooth (quadric) surface; in domain "
            f"when {IN_DOMAIN_FRACTION:.0%} of the frames do"
        )
        return {
            "in_domain": self.in_domain,
            "frames_checked": self.frames_checked,
            "frames_on_surface": self.frames_on_surface,
            "rule": rule,
        }


def surface_fit(depth: np.ndarray, *, fx: float, fy: float, cx: float, cy: float) -> SurfaceFit:
    """How much of one frame's depth lies on one smooth surface.

    depth: (H, W) float metres, 0 where missing. fx, fy, cx, cy: the depth camera's pinhole intrinsics, pixels.
    """
    sampled = np.asarray(depth, float)[::SAMPLE_STEP_PX, ::SAMPLE_STEP_PX]
    rows, cols = np.nonzero(sampled > 0)
    if rows.size < MIN_POINTS:
        return SurfaceFit(points=int(rows.size), inlier_fraction=0.0)
    z = sampled[rows, cols]
    x = (cols * SAMPLE_STEP_PX - cx) * z / fx
    y = (rows * SAMPLE_STEP_PX - cy) * z / fy
    design = np.column_stack([np.ones_like(x), x, y, x * x, x * y, y * y])
    tolerance = INLIER_TOLERANCE * z + INLIER_FLOOR_M
    used = np.ones(z.size, bool)
    for _ in range(REFITS + 1):
        coefficients, *_ = np.linalg.lstsq(design[used], z[used], rcond=None)
        inliers = np.abs(z - design @ coefficients) <= tolerance
        if inliers.sum() < design.shape[1]:
            break
        used = inliers
    return SurfaceFit(points=int(z.size), inlier_fraction=float(inliers.mean()))


def domain_check(fits: Sequence[SurfaceFit]) -> DomainCheck:
    """The recording's verdict from its frames' fits (frames without enough depth are not counted)."""
    checked = [fit for fit in fits if fit.points >= MIN_POINTS]
    on_surface = sum(fit.on_surface for fit in checked)
    in_domain = None if not checked else on_surface >= IN_DOMAIN_FRACTION * len(checked)
    return DomainCheck(in_domain=in_domain, frames_checked=len(checked), frames_on_surface=on_surface)
