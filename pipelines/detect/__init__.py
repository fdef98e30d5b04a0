"""Crack detectors. Importing this package registers every built-in detector."""

from iiw.pipelines.detect import (
    baseline,  # noqa: F401
    crackseg,  # noqa: F401
    iiw,  # noqa: F401
    yolo,  # noqa: F401
)
