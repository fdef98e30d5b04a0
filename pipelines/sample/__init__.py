"""The deterministic synthetic sample flight generator."""
from pipelines.sample.camera import ACIS_CAMERA_TO_BODY, SAMPLE_CAMERA
from pipelines.sample.flight import SampleFlight, generate_flight
from pipelines.sample.sweep import SampleSweep, generate_sweep

__all__ = ["ACIS_CAMERA_TO_BODY", "SAMPLE_CAMERA", "SampleFlight", "SampleSweep", "generate_flight", "generate_sweep"]
