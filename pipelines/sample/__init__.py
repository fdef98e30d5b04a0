"""The synthetic sample flight generator: the deterministic default flight and its seeded variations."""

from iiw.pipelines.sample.camera import ACIS_CAMERA_TO_BODY, SAMPLE_CAMERA
from iiw.pipelines.sample.flight import SampleFlight, generate_flight
from iiw.pipelines.sample.sweep import SampleSweep, generate_sweep
from iiw.pipelines.sample.variation import PanelEdge, RivetPattern, Seam, Variation

__all__ = [
    "ACIS_CAMERA_TO_BODY",
    "SAMPLE_CAMERA",
    "PanelEdge",
    "RivetPattern",
    "SampleFlight",
    "SampleSweep",
    "Seam",
    "Variation",
    "generate_flight",
    "generate_sweep",
]
