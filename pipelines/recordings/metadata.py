"""The JSON side files of folder recordings: objects, finite numbers and the ground truth (docs/flight-format.md)."""

from __future__ import annotations

import json
import math
import numbers
from pathlib import Path
from typing import TypeGuard

from iiw.pipelines.errors import RecordingError

DEFECT_KINDS = ("crack", "scratch", "paint-chip")


def is_number(value: object) -> TypeGuard[float]:
    """True for a finite int or float that is not a bool (JSON true/false are not numbers here)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def read_json_object(path: Path) -> dict:
    """The JSON object stored at `path`; RecordingError if it is unreadable, not JSON or not an object."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as error:
        raise RecordingError(path, f"cannot be read as text ({error})") from error
    except json.JSONDecodeError as error:
        raise RecordingError(path, f"is not valid JSON: {error.msg} at line {error.lineno}") from None
    if not isinstance(data, dict):
        raise RecordingError(path, f"must hold a JSON object, not {type(data).__name__}")
    return data


def read_ground_truth(folder: Path) -> dict | None:
    """The folder's ground_truth.json (docs/flight-format.md), checked for a defect list, or None if absent."""
    path = folder / "ground_truth.json"
    if not path.is_file():
        return None
    data = read_json_object(path)
    defects = data.get("defects")
    if not isinstance(defects, list):
        raise RecordingError(path, "must have a 'defects' list")
    for number, defect in enumerate(defects):
        if not isinstance(defect, dict):
            raise RecordingError(path, f"defect {number} is not an object")
        if defect.get("kind") not in DEFECT_KINDS:
            raise RecordingError(path, f"defect {number} has kind {defect.get('kind')!r}, not one of {DEFECT_KINDS}")
        position = defect.get("position")
        if not (isinstance(position, list) and len(position) == 3 and all(is_number(v) for v in position)):
            raise RecordingError(path, f"defect {number} 'position' must be [x, y, z] in metres, not {position!r}")
    return data
