"""The deterministic synthetic sample flight generator."""

from iiw.pipelines.sample.camera import ACIS_CAMERA_TO_BODY, SAMPLE_CAMERA
from iiw.pipelines.sample.flight import SampleFlight, generate_flight
from iiw.pipelines.sample.sweep import SampleSweep, generate_sweep

__all__ = ["ACIS_CAMERA_TO_BODY", "SAMPLE_CAMERA", "SampleFlight", "SampleSweep", "generate_flight", "generate_sweep"]
