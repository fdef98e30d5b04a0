"""The classical baseline crack detector: thin dark lines found by multi-scale ridge filtering, measured by shape.

Grey conversion; per scale a Hessian ridge strength and a two-sided depth test (the line must be darker than
the surface on both sides), taken as a fraction of the local surface brightness so that exposure, vignetting
and contrast do not matter; hysteresis at the larger of a fixed contrast and a multiple of the image's clutter;
the centre line by non-maximum suppression across the line, keeping only lines no wider than a crack; long
straight lines (panel seams) erased; fragments closer than a gap merged; groups kept when long enough, thin
and elongated, not spanning the image, not a straight stretch of a longer line (a seam, lap joint or rivet
row whose line goes on dark beyond the group's ends), not the rim of a rivet seen from close by (a tight
circular arc) and not a chain of rivet heads seen from further off (mostly on round dark spots).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, model_validator

from iiw.pipelines.detect.iiw.rivets import fit_circles
from iiw.pipelines.detect.types import Detection, DetectorOutput
from iiw.pipelines.images import require_image, to_grey
from iiw.pipelines.params import slider
from iiw.pipelines.registry import register

# sigma^2 * (second derivative) of a Gaussian-profile dark line of std sigma, seen at scale sigma, is depth / 2^1.5:
# this factor makes the response read as the line's depth.
_DEPTH_GAIN = 2.0**1.5
# The surface brightness is the median over a window this many times the largest ridge scale.
_BACKGROUND_WINDOW_PER_SIGMA = 8.0
# Dark areas would blow up a relative contrast: the background is floored at this fraction of its median.
_BACKGROUND_FLOOR_FRACTION = 0.25
# The two-sided depth compares a pixel with the surface this many sigmas away on either side of the ridge.
_SIDE_DISTANCE_PER_SIGMA = 2.5
# Along the rim of a dark blob of radius R the level lines curve by 1/R, which looks like a ridge across the
# rim of curvature |gradient| / R; subtracting this many |gradient| / sigma removes rims of blobs wider than
# sigma / _SLOPE_PENALTY while a line's centre, where the gradient vanishes, keeps its full response.
_SLOPE_PENALTY = 0.5
# Cracks cover a few per cent of an image at most, so this quantile of the response measures the clutter
# (noise, texture) rather than the cracks.
_CLUTTER_QUANTILE = 0.9
# A line's continuation counts as dark where its response is at least this fraction of the threshold: well under
# the hysteresis level, so that a seam's faint stretches count, and over the clutter (at most 1 / clutter_multiple
# of the threshold at the 90th percentile), so that bare paint does not.
_CONTINUATION_LEVEL = 0.35
# The continuation is followed from this many pixels beyond a detection's end (its own blurred tip is not
# evidence); an end with less than this fraction of continuation_px inside the image is not judged.
_CONTINUATION_GAP_PX = 3.0
_MIN_CONTINUATION_INSIDE = 0.5


# The baseline on road and concrete photographs (the defaults are for flights over riveted panels): their cracks
# may cross the whole photo, so the seam limits are lifted.
PHOTO_PARAMS = {"max_span_fraction": 1.0, "max_length_px": 5000.0, "straight_line_px": 5000.0}


class BaselineParams(BaseModel):
    """Parameters of the baseline crack detector."""

    model_config = ConfigDict(extra="forbid")

    ridge_sigma_min_px: float = slider(
        1.0, ge=0.5, le=6.0, step=0.1, unit="px", help="Finest ridge scale (Gaussian sigma), about a thin crack's width"
    )
    ridge_sigma_max_px: float = slider(
        2.0, ge=0.5, le=8.0, step=0.1, unit="px", help="Coarsest ridge scale (Gaussian sigma), half the widest crack"
    )
    scale_count: int = slider(3, ge=1, le=6, step=1, help="Number of ridge scales from the finest to the coarsest")
    contrast_threshold: float = slider(
        0.06,
        ge=0.005,
        le=0.5,
        step=0.005,
        unit="fraction",
        help="Least depth of a crack relative to the surrounding surface brightness (0.06: 6 % darker)",
    )
    clutter_multiple: float = slider(
        3.0,
        ge=0.0,
        le=30.0,
        step=0.5,
        help="The threshold is also at least this many times the image's clutter, the 90th percentile of the "
        "response (noise and surface texture); 0 turns this off",
    )
    hysteresis_ratio: float = slider(
        0.5, ge=0.1, le=1.0, step=0.05, help="Weaker pixels down to this fraction of the threshold extend a crack"
    )
    max_width_px: float = slider(
        5.0,
        ge=1.0,
        le=50.0,
        step=0.5,
        unit="px",
        help="Widest crack (dark width at half depth); wider dark areas such as paint chips are not cracks",
    )
    # 15 px leaves no crack under 37 mm findable from 1.5 m (a 600 px focal length). 8 px was tried (2026-12-18, the
    # calibration refitted; the runs were not kept): the short cracks are detected, but the evidence model rates
    # them with the far commoner short clutter, so benchmarks/findings_quality.py found 33 of 43 development cracks
    # at 1.5 m rather than 32, while a 30 Hz ingest took about 55 % longer (ad hoc, seed 1). A 6 px minimum only for
    # lines that start at a rivet head (where fatigue cracks grow) was tried next, the calibration refitted: on the
    # check seeds 13-20 it reported 180 real and 4 false findings against 178 and 14, but findings_quality found 31
    # of the 43 development cracks at 1.5 m rather than 32: the short lines it adds beside rivets are mostly not
    # cracks, and the refitted model rated the short cracks among them low too (2026-12-18, not kept).
    min_length_px: float = slider(
        15.0, ge=1.0, le=500.0, step=1.0, unit="px", help="Shortest crack, by how far it reaches (its box diagonal)"
    )
    max_length_px: float = slider(
        300.0,
        ge=10.0,
        le=5000.0,
        step=10.0,
        unit="px",
        help="Longest crack (skeleton length); longer dark lines are seams or edges",
    )
    max_span_fraction: float = slider(
        0.5,
        ge=0.05,
        le=1.0,
        step=0.05,
        unit="fraction",
        help="Lines whose box spans more than this fraction of the image width or height are seams",
    )
    straight_line_px: float = slider(
        120.0,
        ge=20.0,
        le=5000.0,
        step=10.0,
        unit="px",
        help="Straight dark lines at least this long are seams: erased, with their extension across the image",
    )
    continuation_px: float = slider(
        200.0,
        ge=0.0,
        le=2000.0,
        step=10.0,
        unit="px",
        help="How far beyond the ends of a straight detection its line is followed: a seam, lap joint or rivet row "
        "goes on past the stretch that was detected, a crack does not. 0 turns the test off",
    )
    max_continuation_fraction: float = slider(
        0.35,
        ge=0.05,
        le=1.0,
        step=0.05,
        unit="fraction",
        help="A straight detection whose line stays dark over more than this fraction of continuation_px beyond "
        "either end is part of a longer line (seam, lap joint, rivet row), not a crack",
    )
    max_straight_rms_px: float = slider(
        2.0,
        ge=0.1,
        le=20.0,
        step=0.1,
        unit="px",
        help="A detection is straight, and its continuation is followed, when its pixels lie this close (RMS) to "
        "their fitted line",
    )
    merge_gap_px: float = slider(4.0, ge=0.0, le=30.0, step=1.0, unit="px", help="Fragments this close are one crack")
    min_elongation: float = slider(
        4.0, ge=1.0, le=100.0, step=0.5, help="Least skeleton length / mean width; compact blobs fall below"
    )
    min_confidence: float = slider(0.3, ge=0.0, le=1.0, step=0.01, help="Detections below this confidence are dropped")
    min_rivet_roundness: float = slider(
        0.35,
        ge=0.1,
        le=1.0,
        step=0.05,
        help="A dark spot whose curvature across its flattest direction is at least this fraction of that across "
        "its steepest (1: a round spot, 0: a line) is a rivet head with its shaded rim",
    )
    max_rim_radius_px: float = slider(
        8.0,
        ge=0.0,
        le=50.0,
        step=0.5,
        unit="px",
        help="A detection whose centre line is an arc of a circle at most this large (a rivet's rim seen from close "
        "by: 3.2 mm at 0.4 m is 5 px) is the shaded rim of a rivet, not a crack. 0 turns the test off",
    )
    max_rim_fit_error_px: float = slider(
        1.0, ge=0.1, le=5.0, step=0.1, unit="px", help="...when its pixels lie this close (RMS) to that circle"
    )
    min_rim_arc_fraction: float = slider(
        0.4,
        ge=0.1,
        le=1.0,
        step=0.05,
        unit="fraction",
        help="...and its centre line runs round at least this fraction of the circle (a gentle curve fits a large "
        "circle too)",
    )
    max_on_rivets_fraction: float = slider(
        1.0,
        ge=0.05,
        le=1.0,
        step=0.05,
        unit="fraction",
        help="A detection with more than this fraction of its centre line on round dark spots (rivet heads and "
        "their rims) is a chain of rivet rims, not a crack; a crack from a rivet has only its first pixels there. "
        "1, the default, turns the test off: beaded cracks (real crack photos) have round dark spots along them too, "
        "so it suits closely riveted panels (try 0.5 with min_rivet_roundness 0.35), not every surface",
    )

    @model_validator(mode="after")
    def _scales_in_order(self) -> BaselineParams:
        if self.ridge_sigma_max_px < self.ridge_sigma_min_px:
            raise ValueError(
                f"ridge_sigma_max_px ({self.ridge_sigma_max_px}) must not be below ridge_sigma_min_px "
                f"({self.ridge_sigma_min_px})"
            )
        return self


@register("detector", "baseline", BaselineParams)
def detect_baseline(image: np.ndarray, *, params: BaselineParams) -> DetectorOutput:
    """Thin dark lines (cracks) by multi-scale ridge filtering, grouped and filtered by length and shape.

    image: (H, W, 3) uint8/uint16 RGB or (H, W) uint8/uint16 grey; not modified.
    Returns kind 'crack' detections: bbox (x0, y0, x1, y1) pixels with x1, y1 exclusive; mask (y1 - y0, x1 - x0)
    bool on the crack's pixels; confidence in 0..1, rising with the line's depth over the threshold and with
    its extent over min_length_px. Sorted by confidence, highest first. No rivets.
    """
    require_image(image, owner="detector 'baseline'")
    grey = to_grey(image)
    height, width = grey.shape
    if height == 0 or width == 0:
        return DetectorOutput(())
    sigmas = np.geomspace(params.ridge_sigma_min_px, params.ridge_sigma_max_px, params.scale_count)
    maps = _ridge_response(grey, sigmas)
    high = max(
        params.contrast_threshold, params.clutter_multiple * float(np.quantile(maps.response, _CLUTTER_QUANTILE))
    )
    region = _hysteresis(maps.response, low=params.hysteresis_ratio * high, high=high)
    centre = region & _ridge_centre(maps.response, maps.across)
    centre[centre] = (
        _line_width(maps.darkness, maps.across, centre, max_width=params.max_width_px) <= params.max_width_px
    )
    seams = _straight_lines(centre, min_length=params.straight_line_px, thickness=2 * math.ceil(2 * sigmas[-1]) + 1)
    region &= ~seams
    centre &= ~seams
    grown = _grow(centre, radius=math.ceil(params.merge_gap_px / 2.0))
    # A group owns the small holes it encloses, so a closed ring (a rivet's groove) measures as a disc.
    enclosed = _fill_small_holes(grown, max_area=(2.0 * params.min_length_px) ** 2) & ~grown
    group_count, groups = cv2.connectedComponents((grown | enclosed).astype(np.uint8), connectivity=8)
    if group_count <= 1:
        return DetectorOutput(())

    length = _skeleton_length(_thin(centre), groups, group_count)
    area = np.bincount(groups[region | enclosed], minlength=group_count).astype(np.float64)
    elongation = length**2 / np.maximum(area, 1.0)
    on_centre = groups[centre]
    strength = np.bincount(on_centre, weights=maps.response[centre], minlength=group_count) / (
        np.maximum(np.bincount(on_centre, minlength=group_count), 1) * high
    )

    # The reported pixels: the region within a pixel of the centre line, so a wide response halo is left out.
    mask = region & cv2.dilate(centre.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & (groups > 0)
    ys, xs = np.nonzero(mask)
    x0, y0, x1, y1 = _boxes(xs, ys, groups[ys, xs], group_count)
    # How far a crack reaches, rather than its skeleton length, decides whether it is long enough: the
    # centre points on a rivet head form a tangle whose skeleton is long but which spans only the rivet.
    extent = np.hypot(x1 - x0, y1 - y0)
    confidence = (1.0 - np.exp(-strength)) * (1.0 - np.exp(-extent / params.min_length_px))
    keep = (
        (extent >= params.min_length_px)
        & (length <= params.max_length_px)
        & (elongation >= params.min_elongation)
        & (x1 - x0 <= params.max_span_fraction * width)
        & (y1 - y0 <= params.max_span_fraction * height)
        & (confidence >= params.min_confidence)
    )
    keep[0] = False
    on_rivets = np.bincount(
        on_centre,
        weights=_near_rivet_heads(maps, low=params.hysteresis_ratio * high, reach=2.0 * sigmas[-1], params=params)[
            centre
        ],
        minlength=group_count,
    ) / np.maximum(np.bincount(on_centre, minlength=group_count), 1)
    keep &= on_rivets <= params.max_on_rivets_fraction
    keep &= ~_rivet_rims(np.where(centre, groups, 0), group_count, length=length, params=params)
    ids = groups[ys, xs]
    for g in np.flatnonzero(keep):
        if _continues_as_line(maps.response, xs[ids == g], ys[ids == g], high=high, params=params):
            keep[g] = False
    detections = [
        Detection(
            kind="crack",
            confidence=float(confidence[g]),
            bbox=(int(x0[g]), int(y0[g]), int(x1[g]), int(y1[g])),
            mask=(groups[y0[g] : y1[g], x0[g] : x1[g]] == g) & mask[y0[g] : y1[g], x0[g] : x1[g]],
        )
        for g in np.flatnonzero(keep)
    ]
    return DetectorOutput(tuple(sorted(detections, key=lambda d: d.confidence, reverse=True)))


def _rivet_rims(labels: np.ndarray, group_count: int, *, length: np.ndarray, params: BaselineParams) -> np.ndarray:
    """(group_count,) bool: groups whose centre pixels (labels (H, W), group id, 0 elsewhere) fit a circle of
    radius at most max_rim_radius_px within max_rim_fit_error_px RMS, round which their skeleton `length`
    (group_count,) px runs for at least min_rim_arc_fraction: the rim of a rivet head, close by."""
    rims = np.zeros(group_count, dtype=bool)
    if params.max_rim_radius_px <= 0 or group_count <= 1:
        return rims
    arcs = fit_circles(labels, group_count - 1)
    rims[1:] = (
        (arcs.radius <= params.max_rim_radius_px)
        & (arcs.error <= params.max_rim_fit_error_px)
        & (length[1:] >= params.min_rim_arc_fraction * 2.0 * np.pi * arcs.radius)
    )
    return rims


def _near_rivet_heads(maps: _RidgeMaps, *, low: float, reach: float, params: BaselineParams) -> np.ndarray:
    """(H, W) bool: within `reach` px of a rivet head, a round dark spot (roundness at least
    min_rivet_roundness) whose strength is a local maximum (3 x 3) of at least `low`. Seen from 0.5 to 2 m a
    rivet's head and shaded rim blur into such a spot, a few pixels across; a crack is a line, not round, but for
    its tips."""
    peaks = (maps.spot >= low) & (maps.roundness >= params.min_rivet_roundness)
    peaks &= maps.spot >= cv2.dilate(maps.spot, np.ones((3, 3), np.uint8))
    return _grow(peaks, radius=math.ceil(reach))


def _continues_as_line(
    response: np.ndarray, xs: np.ndarray, ys: np.ndarray, *, high: float, params: BaselineParams
) -> bool:
    """Whether the detection with pixels (xs, ys) is a straight stretch of a longer dark line (a seam, lap joint or
    rivet row broken up by faint stretches, rivets or noise): its pixels lie within max_straight_rms_px of their
    fitted line, and beyond one of its ends the line's response, the best within a pixel across, stays at least
    _CONTINUATION_LEVEL x the threshold over more than max_continuation_fraction of continuation_px (of the part
    inside the image, when that is at least _MIN_CONTINUATION_INSIDE of it). Long enough that another stretch
    of one crack beyond a gap does not make the line go on. response: (H, W) float32."""
    if params.continuation_px <= 0 or len(xs) < 3:
        return False
    points = np.column_stack([xs, ys]).astype(np.float64)
    centre = points.mean(axis=0)
    _, _, axes = np.linalg.svd(points - centre, full_matrices=False)
    direction, normal = axes[0], axes[1]
    along = (points - centre) @ direction
    if np.sqrt(np.mean(((points - centre) @ normal) ** 2)) > params.max_straight_rms_px:
        return False
    height, width = response.shape
    steps = np.arange(_CONTINUATION_GAP_PX, params.continuation_px + _CONTINUATION_GAP_PX, 1.0)
    for sign, end in ((1.0, along.max()), (-1.0, along.min())):
        beyond = centre + (end + sign * steps)[:, None] * direction
        inside = (beyond[:, 0] >= 0) & (beyond[:, 0] <= width - 1) & (beyond[:, 1] >= 0) & (beyond[:, 1] <= height - 1)
        beyond = beyond[inside]
        if len(beyond) < _MIN_CONTINUATION_INSIDE * len(steps):
            continue
        across = [beyond + offset * normal for offset in (-1.0, 0.0, 1.0)]
        samples = [
            cv2.remap(response, p[None, :, 0].astype(np.float32), p[None, :, 1].astype(np.float32), cv2.INTER_LINEAR)[0]
            for p in across
        ]
        dark = np.max(samples, axis=0) >= _CONTINUATION_LEVEL * high
        if float(np.mean(dark)) > params.max_continuation_fraction:
            return True
    return False


def _gaussian_kernels(sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sampled Gaussian, first and second derivative kernels (for correlation), exact on constants, x and x^2/2."""
    radius = max(1, math.ceil(3.0 * sigma))
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    g0 = np.exp(-(x**2) / (2.0 * sigma**2))
    g0 /= g0.sum()
    g1 = x * g0
    g1 /= (g1 * x).sum()
    g2 = (x**2 - sigma**2) * g0
    g2 -= g0 * g2.sum()
    g2 /= (g2 * x**2).sum() / 2.0
    return g0.astype(np.float32), g1.astype(np.float32), g2.astype(np.float32)


class _RidgeMaps(NamedTuple):
    """response: (H, W) float32 line depth >= 0, a fraction of the surface brightness, best over scales.
    across: (2, H, W) float32 unit vector (x, y) across the line at the best scale.
    darkness: (H, W) float32 how much darker than the surface each pixel is (finest scale), a fraction.
    spot: (H, W) float32 dark-spot strength >= 0, a fraction of the surface brightness like response, best over
    scales: the depth a spot's curvature across its flattest direction gives (zero on lines and bright spots).
    roundness: (H, W) float32 that curvature over the one across the steepest direction, at the spot's scale.
    """

    response: np.ndarray
    across: np.ndarray
    darkness: np.ndarray
    spot: np.ndarray
    roundness: np.ndarray


def _ridge_response(grey: np.ndarray, sigmas: np.ndarray) -> _RidgeMaps:
    """Dark-line depth as a fraction of the local surface brightness, over scales `sigmas`; grey (H, W) float32.

    Per scale sigma the depth is the smaller of two measures, so that each vetoes what fools the other:
    - the Hessian ridge strength sigma^2 * (larger eigenvalue - |smaller eigenvalue|) - sigma * |gradient| / 2,
      zero on blobs, their rims and bright lines;
    - the two-sided depth: how much darker the smoothed pixel is than both points 2.5 sigma away across the
      ridge and than the surface brightness, zero beside edges, on the rims of dark blobs, beside bright
      scratches and inside bright-edged ones.
    """
    height, width = grey.shape
    window = int(2 * round(_BACKGROUND_WINDOW_PER_SIGMA * sigmas[-1]) + 1)
    # A median ignores thin lines, so the surface brightness is that of the bare surface next to them.
    background = cv2.medianBlur(np.clip(grey + 0.5, 0, 255).astype(np.uint8), window).astype(np.float32)
    surface = max(float(np.median(background)), 1.0)
    inverse_background = 1.0 / np.maximum(background, np.float32(_BACKGROUND_FLOOR_FRACTION * surface))

    columns, rows = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    response = np.zeros_like(grey)
    spot = np.zeros_like(grey)
    roundness = np.zeros_like(grey)
    across = np.zeros((2, height, width), dtype=np.float32)
    border = cv2.BORDER_REFLECT
    darkness = None
    for sigma in sigmas:
        g0, g1, g2 = _gaussian_kernels(float(sigma))
        smoothed = cv2.sepFilter2D(grey, cv2.CV_32F, g0, g0, borderType=border)
        if darkness is None:
            darkness = (background - smoothed) * inverse_background
        ixx = cv2.sepFilter2D(grey, cv2.CV_32F, g2, g0, borderType=border)
        iyy = cv2.sepFilter2D(grey, cv2.CV_32F, g0, g2, borderType=border)
        ixy = cv2.sepFilter2D(grey, cv2.CV_32F, g1, g1, borderType=border)
        ix = cv2.sepFilter2D(grey, cv2.CV_32F, g1, g0, borderType=border)
        iy = cv2.sepFilter2D(grey, cv2.CV_32F, g0, g1, borderType=border)
        half_difference = 0.5 * (ixx - iyy)
        radius = cv2.magnitude(half_difference, ixy)
        half_trace = 0.5 * (ixx + iyy)
        # The larger eigenvalue minus the smaller's magnitude: t + r - |t - r| = 2 min(t, r).
        curvature = 2.0 * np.minimum(half_trace, radius)
        slope = np.float32(_SLOPE_PENALTY / sigma) * cv2.magnitude(ix, iy)
        ridge = np.float32(sigma**2 * _DEPTH_GAIN) * (curvature - slope)

        # Unit vector across the ridge (eigenvector of the larger eigenvalue) from the double angle.
        safe_radius = np.maximum(radius, np.float32(1e-12))
        cos_double = np.where(radius > 0, half_difference / safe_radius, np.float32(1.0))
        across_x = np.sqrt(np.maximum(0.5 * (1.0 + cos_double), 0.0))
        across_y = np.copysign(np.sqrt(np.maximum(0.5 * (1.0 - cos_double), 0.0)), ixy)
        step = np.float32(_SIDE_DISTANCE_PER_SIGMA * sigma)
        side_a = cv2.remap(
            smoothed, columns + step * across_x, rows + step * across_y, cv2.INTER_LINEAR, borderMode=border
        )
        side_b = cv2.remap(
            smoothed, columns - step * across_x, rows - step * across_y, cv2.INTER_LINEAR, borderMode=border
        )
        # Darker than the surface around it too: a bright-edged scratch is darker than its own raised edges at
        # 2.5 sigma but no darker than the paint.
        depth = np.minimum(np.minimum(side_a, side_b), background) - smoothed

        scale_response = np.minimum(ridge, depth) * inverse_background
        wins = scale_response > response
        np.copyto(response, scale_response, where=wins)
        np.copyto(across[0], across_x, where=wins)
        np.copyto(across[1], across_y, where=wins)
        # A dark spot curves up in every direction: its smaller eigenvalue is positive, a line's about zero. It is
        # darker than the surface along the line too, which the shoulders and tips of a line are not.
        flattest = half_trace - radius
        along_a = cv2.remap(
            smoothed, columns - step * across_y, rows + step * across_x, cv2.INTER_LINEAR, borderMode=border
        )
        along_b = cv2.remap(
            smoothed, columns + step * across_y, rows - step * across_x, cv2.INTER_LINEAR, borderMode=border
        )
        spot_depth = np.minimum(np.minimum(along_a, along_b), np.minimum(side_a, side_b)) - smoothed
        scale_spot = np.minimum(np.float32(sigma**2 * _DEPTH_GAIN) * flattest, spot_depth) * inverse_background
        wins = scale_spot > spot
        np.copyto(spot, scale_spot, where=wins)
        np.copyto(roundness, flattest / np.maximum(half_trace + radius, np.float32(1e-12)), where=wins)
    assert darkness is not None  # set at the first scale, and sigmas[-1] above already needs one
    return _RidgeMaps(response, across, darkness, spot, roundness)


def _hysteresis(response: np.ndarray, *, low: float, high: float) -> np.ndarray:
    """(H, W) bool: 8-connected regions above `low` that reach `high` somewhere."""
    weak = (response >= low).astype(np.uint8)
    count, labels = cv2.connectedComponents(weak, connectivity=8)
    seeded = np.zeros(count, dtype=bool)
    seeded[labels[response >= high]] = True
    seeded[0] = False
    return seeded[labels]


def _ridge_centre(response: np.ndarray, across: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels whose response is at least that one pixel to either side across the line."""
    height, width = response.shape
    columns, rows = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    centre = response > 0
    for sign in (1.0, -1.0):
        beside = cv2.remap(
            response,
            columns + sign * across[0],
            rows + sign * across[1],
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REFLECT,
        )
        centre &= response >= beside
    return centre


def _line_width(darkness: np.ndarray, across: np.ndarray, centre: np.ndarray, *, max_width: float) -> np.ndarray:
    """Width in px of the dark line at each `centre` pixel (row-major order), up to a little over `max_width`.

    Counted across the line, in 1 px steps each way, while the darkness stays at least half the centre's
    (the full width at half maximum).
    """
    ys, xs = np.nonzero(centre)
    if len(ys) == 0:
        return np.zeros(0, dtype=np.float32)
    half = 0.5 * darkness[ys, xs]
    width = np.ones(len(ys), dtype=np.float32)
    steps = math.ceil(max_width / 2.0) + 1
    for sign in (1.0, -1.0):
        inside = np.ones(len(ys), dtype=bool)
        for step in range(1, steps + 1):
            offset = np.float32(sign * step)
            map_x = (xs + offset * across[0][ys, xs]).astype(np.float32)[None, :]
            map_y = (ys + offset * across[1][ys, xs]).astype(np.float32)[None, :]
            sample = cv2.remap(darkness, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)[0]
            inside &= sample >= half
            width += inside
    return width


def _straight_lines(mask: np.ndarray, *, min_length: float, thickness: int) -> np.ndarray:
    """(H, W) bool bands, `thickness` px wide, along every straight run of `mask` at least `min_length` px long.

    Each band spans the whole image: a seam crosses the view, and where rivets or noise break its line into
    short pieces those pieces are erased with it.
    """
    height, width = mask.shape
    band = np.zeros(mask.shape, dtype=np.uint8)
    # Thickened by a pixel each way, so that a seam's centre line that jogs by a pixel still counts as one line.
    thick = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8))
    lines = cv2.HoughLinesP(
        thick,
        rho=1,
        theta=np.pi / 180,
        threshold=max(1, int(0.5 * min_length)),
        minLineLength=min_length,
        maxLineGap=3,
    )
    reach = float(width + height)
    for x_start, y_start, x_end, y_end in [] if lines is None else lines.reshape(-1, 4):
        start, end = np.array([x_start, y_start], dtype=np.float64), np.array([x_end, y_end], dtype=np.float64)
        direction = (end - start) / max(float(np.linalg.norm(end - start)), 1e-9)
        first, last = start - reach * direction, start + reach * direction
        cv2.line(band, (int(first[0]), int(first[1])), (int(last[0]), int(last[1])), 1, thickness)
    return band.astype(bool)


def _fill_small_holes(mask: np.ndarray, *, max_area: float) -> np.ndarray:
    """`mask` with its enclosed holes of at most `max_area` px filled (a ring-shaped rim becomes a disc)."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats((~mask).astype(np.uint8), connectivity=4)
    small = stats[:, cv2.CC_STAT_AREA] <= max_area
    on_border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    small[on_border] = False
    small[0] = False
    return mask | small[labels]


def _grow(mask: np.ndarray, *, radius: int) -> np.ndarray:
    """`mask` dilated by a disc of `radius` px: fragments up to 2 * radius apart touch afterwards."""
    if radius <= 0:
        return mask.copy()
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    return cv2.dilate(mask.astype(np.uint8), disc).astype(bool)


def _zhang_suen_tables() -> tuple[np.ndarray, np.ndarray]:
    """For each 8-neighbour code (bit i = neighbour P(i+2), clockwise from north), may it be removed in pass 1 / 2."""
    first = np.zeros(256, dtype=bool)
    second = np.zeros(256, dtype=bool)
    for code in range(256):
        p = [(code >> i) & 1 for i in range(8)]  # P2 N, P3 NE, P4 E, P5 SE, P6 S, P7 SW, P8 W, P9 NW
        neighbours = sum(p)
        transitions = sum(p[i] == 0 and p[(i + 1) % 8] == 1 for i in range(8))
        if not (2 <= neighbours <= 6 and transitions == 1):
            continue
        north, east, south, west = p[0], p[2], p[4], p[6]
        first[code] = north * east * south == 0 and east * south * west == 0
        second[code] = north * east * west == 0 and north * south * west == 0
    return first, second


_REMOVABLE_FIRST, _REMOVABLE_SECOND = _zhang_suen_tables()
# (dy, dx) of P2..P9, matching the bit order of the tables.
_NEIGHBOUR_OFFSETS = ((-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1))


def _neighbour_codes(padded: np.ndarray, ys: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """8-neighbour codes of the pixels (ys, xs) (padded coordinates) of a 1-px padded uint8 0/1 image."""
    codes = np.zeros(len(ys), dtype=np.uint8)
    for bit, (dy, dx) in enumerate(_NEIGHBOUR_OFFSETS):
        codes |= padded[ys + dy, xs + dx] << np.uint8(bit)
    return codes


def _thin(mask: np.ndarray) -> np.ndarray:
    """(H, W) bool one-pixel-wide skeleton of `mask` (Zhang-Suen thinning).

    Each sub-iteration looks only at the pixels still set: a crack mask covers a few per cent of a frame, so
    this is what keeps thinning from costing a live frame tens of milliseconds."""
    padded = np.pad(mask.astype(np.uint8), 1)
    ys, xs = np.nonzero(padded)
    changed = True
    while changed:
        changed = False
        for table in (_REMOVABLE_FIRST, _REMOVABLE_SECOND):
            removable = table[_neighbour_codes(padded, ys, xs)]
            if removable.any():
                padded[ys[removable], xs[removable]] = 0
                ys, xs = ys[~removable], xs[~removable]
                changed = True
    return padded[1:-1, 1:-1].astype(bool)


def _skeleton_length(skeleton: np.ndarray, groups: np.ndarray, group_count: int) -> np.ndarray:
    """(group_count,) float64 skeleton length per group in px: 1 per orthogonal link, sqrt 2 per diagonal link.

    A diagonal link is not counted where an orthogonal corner already joins its two pixels, and every group
    with a skeleton gets 1 for its first pixel, so a straight run of n pixels measures n.
    """
    s = np.pad(skeleton, 1)
    centre = s[1:-1, 1:-1]
    east, south = s[1:-1, 2:], s[2:, 1:-1]
    west, south_east, south_west = s[1:-1, :-2], s[2:, 2:], s[2:, :-2]
    links = (centre & east).astype(np.float64) + (centre & south)
    links += math.sqrt(2.0) * (centre & south_east & ~east & ~south)
    links += math.sqrt(2.0) * (centre & south_west & ~west & ~south)
    length = np.bincount(groups.ravel(), weights=links.ravel(), minlength=group_count)
    has_skeleton = np.bincount(groups[skeleton], minlength=group_count) > 0
    return length + has_skeleton


def _boxes(
    xs: np.ndarray, ys: np.ndarray, ids: np.ndarray, group_count: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per group id (0..group_count - 1) the tight box x0, y0, x1, y1 (exclusive) of its pixels; 0 for empty groups."""
    x0 = np.zeros(group_count, dtype=np.int64)
    y0, x1, y1 = x0.copy(), x0.copy(), x0.copy()
    order = np.argsort(ids, kind="stable")
    sorted_ids = ids[order]
    present, starts = np.unique(sorted_ids, return_index=True)
    x0[present] = np.minimum.reduceat(xs[order], starts)
    y0[present] = np.minimum.reduceat(ys[order], starts)
    x1[present] = np.maximum.reduceat(xs[order], starts) + 1
    y1[present] = np.maximum.reduceat(ys[order], starts) + 1
    return x0, y0, x1, y1
