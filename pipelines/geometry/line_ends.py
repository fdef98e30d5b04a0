"""Where a crack's centre line really ends: at the rim of the rivet it starts from, or at its visible tip.

A detector's mask says roughly where a crack is, but its ends are the detector's: thresholds, thinning and
dilation move them by a pixel or two, which at 1 m is 2-3 mm of length. Both ends are therefore found again
in the image itself.

Rivet ends. Skin cracks start at rivet holes, so a crack's mask usually runs on over the dark rim of the rivet it starts
from (and often across the head to its far rim): measured to its end, the line is a rivet diameter too long.
Each end of the line is tested for a rivet head: a head brighter than a dark rim that goes all the way round
it, of the rivet's radius in millimetres at the depth there (through the intrinsics), centred within a rim's
reach of the end. Where one is found, the line is cut where it enters the rim, which is where the crack
begins. A crack's own end has paint on its far side, so it never looks like a rim. At 1 m a 3.2 mm rivet is
under 2 pixels in radius; much further off its rim is not resolved and no end is cut.

Free ends. A dark line blurred by the optics keeps half its contrast exactly at its end (for any symmetric
blur), so the tip is where the crack's contrast against the paint on either side of it falls to half its
typical contrast along the line: looked for from a little inside the end out to a few pixels beyond it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from iiw.pipelines.statistics import median

# The dark rim is looked for at these fractions of the rivet's radius: blur and the head's own shading draw
# the darkest ring inside the rim's outer edge, and rivet heads come in sizes.
_RIM_FACTORS = (0.6, 0.75, 0.9)
# Samples around a candidate rim; this many of them may be bright (a highlight on the head, a gap in the rim).
_RIM_SAMPLES = 12
_BRIGHT_RIM_SAMPLES = 2
# The head's brightness is sampled on a circle of this fraction of the rim radius (its very centre is a
# single pixel, too noisy alone).
_HEAD_FRACTION = 0.35
# Candidate centres: a grid of this pitch, at most the rim radius plus the margin from the line's end.
_GRID_STEP_PX = 0.25
_CENTRE_MARGIN_PX = 1.5
# An end within the rim plus this many pixels of a rivet's centre ends at the rivet.
_AT_RIM_PX = 1.0


@dataclass(frozen=True)
class RivetEnd:
    """A rivet head found at one end of a crack line: centre (x, y) in pixels, the rivet's radius there in
    pixels, and the contrast of head over rim that found it (a fraction of the local brightness)."""

    x: float
    y: float
    radius_px: float
    contrast: float


def rim_contrast(grey: np.ndarray, centres: np.ndarray, *, rim_px: np.ndarray, brightness: float) -> np.ndarray:
    """(K,) how much brighter the head is than its rim, for candidate centres (K, 2) x, y in `grey` ((H, W)
    float32): the mean on a circle of _HEAD_FRACTION x rim_px minus the (_BRIGHT_RIM_SAMPLES + 1)-th brightest
    of _RIM_SAMPLES samples on the circle of rim_px ((K,), each centre's rim radius in pixels), over `brightness`
    (window_brightness(grey)). A rivet's dark rim goes all the way round, so even its brighter samples are darker
    than the head; beside a crack, the far side of the circle lies on paint and the contrast is about zero."""
    angles = np.arange(_RIM_SAMPLES) * 2 * np.pi / _RIM_SAMPLES
    circle = np.column_stack([np.cos(angles), np.sin(angles)])
    radius = rim_px[:, None]

    def sampled(scale: float, around: np.ndarray) -> np.ndarray:
        x = (centres[:, None, 0] + scale * radius * around[None, :, 0]).astype(np.float32)
        y = (centres[:, None, 1] + scale * radius * around[None, :, 1]).astype(np.float32)
        return cv2.remap(grey, x, y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    head = sampled(_HEAD_FRACTION, circle[::3]).mean(axis=1)
    rim = np.sort(sampled(1.0, circle), axis=1)[:, -(_BRIGHT_RIM_SAMPLES + 1)]
    return (head - rim) / brightness


def window_brightness(grey: np.ndarray) -> float:
    """The median brightness of a window (at least 1), that rim contrasts are fractions of."""
    return max(float(median(grey.ravel())), 1.0)


def rivet_at_end(
    grey: np.ndarray, end_px: np.ndarray, *, radius_px: float, min_contrast: float, brightness: float
) -> RivetEnd | None:
    """The rivet head whose rim best surrounds a point near `end_px` (x, y) in `grey` ((H, W) float32), or
    None when no candidate reaches min_contrast (rim_contrast). radius_px: the rivet's radius there.
    brightness: window_brightness(grey), taken once for both ends of a line. Every rim size of _RIM_FACTORS is
    tried on a grid of centres within its reach; the best contrast over all of them wins (the smaller rim on a
    tie)."""
    if radius_px <= 0:
        return None
    centres, rims = [], []
    for factor in _RIM_FACTORS:
        rim_px = factor * radius_px
        reach = rim_px + _CENTRE_MARGIN_PX
        offsets = np.arange(-reach, reach + 1e-9, _GRID_STEP_PX)
        dx, dy = np.tile(offsets, len(offsets)), np.repeat(offsets, len(offsets))  # np.meshgrid, ravelled
        inside = np.hypot(dx, dy) <= reach
        centres.append(np.column_stack([end_px[0] + dx[inside], end_px[1] + dy[inside]]))
        rims.append(np.full(int(np.count_nonzero(inside)), rim_px))
    candidates = np.concatenate(centres)
    contrast = rim_contrast(grey, candidates, rim_px=np.concatenate(rims), brightness=brightness)
    k = int(np.argmax(contrast))
    if contrast[k] < min_contrast:
        return None
    return RivetEnd(float(candidates[k, 0]), float(candidates[k, 1]), radius_px, float(contrast[k]))


def refine_ends(
    line_px: np.ndarray,
    grey: np.ndarray,
    *,
    radius_px: np.ndarray,
    min_contrast: float,
    side_px: float,
    max_cut_fraction: float = 0.4,
) -> tuple[np.ndarray, list[RivetEnd]]:
    """(M, 2) line (N, 2) x, y with each end moved to where the crack ends, and the rivets it was cut at.

    An end that runs into a rivet head (rivet_at_end) is cut where it enters the rim, if that is within
    max_cut_fraction of the line's length from the end; any other end is moved to the crack's tip
    (_tip_of_last). radius_px: (2,) rivet radius in pixels at the first and at the last point. side_px: how
    far either side of the line the paint is sampled (beyond the crack's half width).
    """
    line = np.asarray(line_px, dtype=np.float64)
    if len(line) < 3:
        return line, []
    ends: list[RivetEnd | None] = [
        None,
        None,
    ]  # rivet at the last end, then at the first (as the line is reversed in turn)
    brightness = window_brightness(grey)
    for end in range(2):
        rivet = rivet_at_end(
            grey, line[-1], radius_px=float(radius_px[1 - end]), min_contrast=min_contrast, brightness=brightness
        )
        if rivet is not None:
            shortened = _cut_last(line, rivet, max_cut_fraction=max_cut_fraction)
            if shortened is not None:
                line, ends[end] = shortened, rivet
        line = line[::-1]
    # Tips after both rivet cuts, so that the typical contrast is measured on the crack alone.
    typical = float(median(line_contrast(grey, _resampled(line, step_px=1.0), side_px=side_px)))
    if typical > 0:
        for end in range(2):
            if ends[end] is None:
                line = _tip_of_last(line, grey, typical=typical, side_px=side_px)
            line = line[::-1]
    return line, [e for e in ends if e is not None]


def search_margin_px(*, radius_px: float, side_px: float) -> float:
    """How far beyond a line's ends refine_ends samples the image, pixels: a rivet's far rim, or the paint
    beside a tip looked for _TIP_BEYOND_PX beyond the end."""
    return max(2 * radius_px + _CENTRE_MARGIN_PX, _TIP_BEYOND_PX + side_px + max(_ACROSS_PX)) + 1.0


# A tip is looked for from this far inside the line's end to this far beyond it (pixels), in steps of
# _TIP_STEP_PX; the line's direction at its end is the chord over its last _HEADING_PX.
_TIP_INSIDE_PX = 3.0
_TIP_BEYOND_PX = 6.0
_TIP_STEP_PX = 0.25
_HEADING_PX = 4.0
# Offsets across the line (pixels) searched for its darkest point.
_ACROSS_PX = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
# The contrast must stay below half for this far (pixels) before the crack counts as ended: noise or a
# faint stretch dips below half for a sample or two.
_TIP_RUN_PX = 1.0


def line_contrast(
    grey: np.ndarray, points: np.ndarray, *, side_px: float, normals: np.ndarray | None = None
) -> np.ndarray:
    """(K,) how much darker `grey` is at points (K, 2) x, y than the mean of the two points side_px either
    side of it across the line (normals (K, 2), unit; from the points' own sequence when None). The dark
    side is the darkest of _ACROSS_PX offsets across the line: a line a pixel wide is only as good as its
    centre line, which may sit half a pixel off it."""
    if normals is None:
        tangents = np.gradient(points, axis=0) if len(points) > 1 else np.array([[1.0, 0.0]])
        tangents /= np.maximum(np.linalg.norm(tangents, axis=1, keepdims=True), 1e-12)
        normals = np.column_stack([-tangents[:, 1], tangents[:, 0]])
    across = np.concatenate([_ACROSS_PX, [side_px, -side_px]])
    samples = points[:, None, :] + across[None, :, None] * normals[:, None, :]
    values = cv2.remap(
        grey,
        samples[..., 0].astype(np.float32),
        samples[..., 1].astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )
    return (values[:, -2] + values[:, -1]) / 2 - values[:, :-2].min(axis=1)


def _resampled(line: np.ndarray, *, step_px: float) -> np.ndarray:
    """The polyline (N, 2) resampled at equal arc-length steps (its end points kept)."""
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
    targets = np.linspace(0.0, along[-1], max(int(np.ceil(along[-1] / step_px)), 1) + 1)
    return np.column_stack([np.interp(targets, along, line[:, k]) for k in range(2)])


def _tip_of_last(line: np.ndarray, grey: np.ndarray, *, typical: float, side_px: float) -> np.ndarray:
    """The line with its last end moved to where the crack's contrast falls to half of `typical`, walking out
    from _TIP_INSIDE_PX inside the end (along the line, then straight on along its heading) to
    _TIP_BEYOND_PX beyond it. Unchanged where the contrast is already below half at the start."""
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
    total = along[-1]
    inside = min(_TIP_INSIDE_PX, total / 2)
    heading = line[-1] - line[int(np.searchsorted(along, total - _HEADING_PX, side="right")) - 1]
    if np.linalg.norm(heading) < 1e-9:
        return line
    heading = heading / np.linalg.norm(heading)
    # Arc-length positions from `inside` before the end to _TIP_BEYOND_PX after it (negative: on the line).
    offsets = np.arange(-inside, _TIP_BEYOND_PX + 1e-9, _TIP_STEP_PX)
    on_line = offsets <= 0
    points = np.empty((len(offsets), 2))
    points[on_line] = np.column_stack([np.interp(total + offsets[on_line], along, line[:, k]) for k in range(2)])
    points[~on_line] = line[-1] + offsets[~on_line, None] * heading
    normal = np.array([-heading[1], heading[0]])
    contrast = line_contrast(grey, points, side_px=side_px, normals=np.broadcast_to(normal, points.shape))
    half = typical / 2
    if contrast[0] < half:
        return line
    run = int(round(_TIP_RUN_PX / _TIP_STEP_PX))
    # Samples that start a run of `run` samples below half (a run cut short by the window's end counts).
    below = np.concatenate([contrast < half, np.ones(run - 1, dtype=bool)])
    ended = np.flatnonzero(sliding_window_view(below, run).all(axis=1))
    if not len(ended):
        tip = offsets[-1]
    else:
        k = int(ended[0])  # contrast falls through half between samples k - 1 and k
        tip = offsets[k - 1] + (contrast[k - 1] - half) / (contrast[k - 1] - contrast[k]) * _TIP_STEP_PX
    if tip <= 0:
        kept = along < total + tip
        end = np.array([np.interp(total + tip, along, line[:, k]) for k in range(2)])
        return np.vstack([line[kept], end])
    return np.vstack([line, line[-1] + tip * heading])


def _cut_last(line: np.ndarray, rivet: RivetEnd, *, max_cut_fraction: float) -> np.ndarray | None:
    """The line up to where it first enters the rivet's rim (walking from its first point), or as it is if it
    ends at the rim; None if it ends short of the rim or the cut would take more than max_cut_fraction of it
    (the rim belongs to something else). The mask may run on across the head and out past its far rim."""
    distance = np.hypot(line[:, 0] - rivet.x, line[:, 1] - rivet.y)
    inside = np.flatnonzero(distance <= rivet.radius_px)
    if not len(inside):  # the line stops short of the rivet: at its rim, or not at this rivet at all
        return line if distance[-1] <= rivet.radius_px + _AT_RIM_PX else None
    k = int(inside[0]) - 1  # the last point outside before the line enters the rim
    if k < 0:
        return None
    a, b = line[k], line[k + 1]
    # Where the segment a -> b enters the rim circle: the smaller root of |a + t (b - a) - c| = r.
    d, f = b - a, a - np.array([rivet.x, rivet.y])
    qa, qb, qc = d @ d, 2 * f @ d, f @ f - rivet.radius_px**2
    t = (-qb - np.sqrt(max(qb * qb - 4 * qa * qc, 0.0))) / (2 * qa) if qa > 0 else 0.0
    crossing = a + np.clip(t, 0.0, 1.0) * d
    steps = np.linalg.norm(np.diff(line, axis=0), axis=1)
    removed = float(steps[k + 1 :].sum() + np.linalg.norm(b - crossing))
    if removed > max_cut_fraction * float(steps.sum()):
        return None
    return np.vstack([line[: k + 1], crossing])
