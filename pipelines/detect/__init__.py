"""Crack detectors. Importing this package registers every built-in detector."""
from pipelines.detect import (
    baseline,  # noqa: F401
    crackseg,  # noqa: F401
    iiw,  # noqa: F401
    yolo,  # noqa: F401
)
