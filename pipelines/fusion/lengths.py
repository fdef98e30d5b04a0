"""A fused crack's length from the lengths its views measured."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from iiw.pipelines.geometry.backproject import Observation
from iiw.pipelines.statistics import median

# A length counts as consistent with the others within this many robust standard deviations of their median,
# the deviation being at least _LENGTH_SPREAD_FLOOR of the median (so that identical lengths do not make every
# slightly different one an outlier).
_LENGTH_CONSISTENCY_SIGMAS = 3.0
_LENGTH_SPREAD_FLOOR = 0.03


@dataclass(frozen=True)
class FusedLength:
    """A crack's length from its views, metres: length_m, the median of the consistent views; sigma_m, their
    robust standard deviation (1.4826 MAD, at least 3 % of the length), None from a single view."""

    length_m: float
    sigma_m: float | None


def consistent_length(lengths: Sequence[float | None]) -> FusedLength | None:
    """A crack's length from the lengths (metres) of its observations: the median of those that are not outliers
    (within 3 robust sigmas of the median, sigma = max(1.4826 MAD, 3 % of the median)), with their spread. None
    when none is known.

    Not the longest view: with its ends found in the image (pipelines.geometry.line_ends) a view is as likely to
    overshoot a crack's tip as to stop short of it, and the longest one is the one that ran on into a
    neighbouring seam, scratch or rivet rim. The outlier test removes views that merged with something (far too
    long) or lost much of the crack (far too short) before the median is taken.
    """
    known = np.array([v for v in lengths if v is not None], dtype=np.float64)
    if not known.size:
        return None
    middle = float(median(known))
    sigma = _spread(known, middle)
    consistent = known[np.abs(known - middle) <= _LENGTH_CONSISTENCY_SIGMAS * sigma]
    length = float(median(consistent))
    return FusedLength(length, _spread(consistent, length) if len(consistent) > 1 else None)


def _spread(lengths: np.ndarray, middle: float) -> float:
    """Robust standard deviation of lengths (metres) about their median `middle`, floored at _LENGTH_SPREAD_FLOOR
    of it."""
    return max(1.4826 * float(median(np.abs(lengths - middle))), _LENGTH_SPREAD_FLOOR * middle)


# A crack's length is taken from the views that found its rivet once at least this many did, and at least
# this share of its views: one stray rim at a free end must not choose the length.
_MIN_RIVET_VIEWS = 2
_MIN_RIVET_VIEW_SHARE = 0.25


def measured_from_rivets(views: list[Observation]) -> list[Observation]:
    """The views to take a crack's length from: those that cut it at the most rivet rims, when enough did (a
    view that missed the rivet a crack starts from measured it across the rivet), else all of them."""
    most = max((o.rivet_ends or 0) for o in views)
    at_rivets = [o for o in views if (o.rivet_ends or 0) == most]
    enough = len(at_rivets) >= max(_MIN_RIVET_VIEWS, _MIN_RIVET_VIEW_SHARE * len(views))
    return at_rivets if most and enough else views
