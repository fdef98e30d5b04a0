"""A median without np.median's general machinery: fusion takes medians of a few values many thousand times a
flight, and the locator's robust surface fit two of a few thousand in each iteration, for every detection."""

from __future__ import annotations

import numpy as np


def median(values: np.ndarray) -> np.ndarray:
    """np.median(values, axis=0), the same value. values: (N, ...), N at least 1, no NaN."""
    values = np.asarray(values)
    middle = len(values) // 2
    if len(values) % 2:
        return np.partition(values, middle, axis=0)[middle]
    ordered = np.partition(values, (middle - 1, middle), axis=0)
    return (ordered[middle - 1] + ordered[middle]) / 2.0
