"""The features the calibration model reads from a finding's evidence: how many of the frames that could have
seen it did, how sure the detector was, and how consistently its views place, size and orient it."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from iiw.pipelines.evidence.visibility import Evidence
from iiw.pipelines.geometry.backproject import Observation

FEATURE_NAMES = (
    "log_frames_detected",
    "log_frames_in_view",
    "detected_share",
    "log_frames_missed",
    "max_score",
    "mean_score",
    "log_position_spread_mm",
    "length_spread",
    "width_spread",
    "orientation_spread",
    "log_length_mm",
    "log_length_mm_squared",
    "log_width_mm",
    "log_width_mrad",
    "log_width_mrad_squared",
    "log_relative_range",
    "log_lateral_deviation",
    "log_length_x_log_frames_detected",
)
# The floor under a line's relative lateral deviation before its log: 0.1 % of its length, well below what depth
# noise gives a straight line (the median over the calibration flights' false findings is 1.7 %, over cracks 2.4 %).
_DEVIATION_FLOOR = 1e-3


def evidence_features(
    evidence: Evidence,
    *,
    members: Sequence[Observation],
    position: np.ndarray,
    length_m: float | None,
    flight_range_m: float,
) -> np.ndarray:
    """(len(FEATURE_NAMES),) float64 features of one finding.

    members: the observations fused into it (at least one). position: (3,) its fused world position, metres.
    length_m: its fused length (None when unmeasured: the members' median). Spreads are robust relative ones
    (median absolute deviation over the median); they are 0 for a finding seen once, since one view cannot
    disagree with itself, which the frame counts already say. Widths are the members' mean widths (0 where the
    locator measures none); the width in milliradians is the width over the range it was seen at (what decides
    its size in pixels), and the squares let a model prefer a middle size to both extremes. flight_range_m: the
    distance (metres) to the structure the flight inspects (assess: the near quartile of all its observations'
    ranges); a finding seen much further away lies on something behind it. The lateral deviation (_lateral_deviation)
    tells a crack, which wanders, from a seam, a lap joint or a desk's edge, which run straight. The product of
    log length and log frames detected lets a long finding seen in many frames (a crack far off, a few pixels wide)
    read otherwise than a long one seen in a few (a seam or an edge the detector fires on now and then), which the
    length's own terms cannot.
    """
    scores = np.array([o.confidence for o in members], dtype=np.float64)
    positions = np.array([o.position for o in members], dtype=np.float64)
    lengths = np.array([o.length_m for o in members], dtype=np.float64)
    widths = np.array([o.width_mean_m or 0.0 for o in members], dtype=np.float64)
    # Frames where more than one member landed (a crack broken by the image border) count once.
    detected = max(evidence.frames_detected, 1)
    median_length = float(np.median(lengths))
    ranges = np.array([o.depth_m for o in members], dtype=np.float64)
    log_length = np.log1p(1000.0 * (length_m if length_m is not None else median_length))
    log_width_mrad = np.log1p(1000.0 * float(np.median(widths / np.maximum(ranges, 1e-6))))
    return np.array(
        [
            np.log(detected),
            np.log(max(evidence.frames_in_view, detected)),
            detected / max(evidence.frames_in_view, detected),
            np.log1p(len(evidence.missed)),
            float(scores.max()),
            float(scores.mean()),
            np.log1p(1000.0 * float(np.median(np.linalg.norm(positions - position, axis=1)))),
            _relative_spread(lengths),
            _relative_spread(widths),
            _orientation_spread(members),
            log_length,
            log_length**2,
            np.log1p(1000.0 * float(np.median(widths))),
            log_width_mrad,
            log_width_mrad**2,
            np.log(float(np.median(ranges)) / flight_range_m),
            np.log(_DEVIATION_FLOOR + _lateral_deviation(members)),
            log_length * np.log(detected),
        ]
    )


def _relative_spread(values: np.ndarray) -> float:
    """Median absolute deviation over the median (0 when the median is 0)."""
    median = float(np.median(values))
    return float(np.median(np.abs(values - median))) / median if median > 0 else 0.0


def _lateral_deviation(members: Sequence[Observation]) -> float:
    """The median over the members' lines (world polylines of 3 points or more) of their root-mean-square distance
    across their main direction, within the plane of their two main directions, over their extent along it; 0 when
    no member has such a line (two points make a straight one)."""
    deviations = []
    for o in members:
        if o.polyline is None or len(o.polyline) < 3:
            continue
        points = np.asarray(o.polyline, dtype=np.float64)
        points = points - points.mean(axis=0)
        _, _, axes = np.linalg.svd(points, full_matrices=False)
        extent = float(np.ptp(points @ axes[0]))
        if extent > 0:
            deviations.append(float(np.sqrt(np.mean((points @ axes[1]) ** 2))) / extent)
    return float(np.median(deviations)) if deviations else 0.0


def _orientation_spread(members: Sequence[Observation]) -> float:
    """1 - the mean resultant length of the members' line directions, sign-free (doubled angles in the plane of
    the two main directions of their lines): 0 when all run the same way, near 1 when they point anywhere."""
    directions = []
    for o in members:
        if o.polyline is not None and len(o.polyline) >= 2:
            chord = np.asarray(o.polyline[-1], dtype=np.float64) - np.asarray(o.polyline[0], dtype=np.float64)
            if np.linalg.norm(chord) > 0:
                directions.append(chord / np.linalg.norm(chord))
    if len(directions) < 2:
        return 0.0
    d = np.array(directions)
    # The plane the directions span (the surface); within it, a direction and its opposite are one line.
    _, _, axes = np.linalg.svd(d, full_matrices=False)
    angles = np.arctan2(d @ axes[1], d @ axes[0])
    return float(1.0 - np.hypot(np.mean(np.cos(2 * angles)), np.mean(np.sin(2 * angles))))
