"""Crack detectors. Importing this package registers every built-in detector."""
from pipelines.detect import baseline  # noqa: F401
