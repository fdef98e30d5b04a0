"""The deterministic synthetic sample flight generator."""
from pipelines.sample.camera import ACIS_CAMERA_TO_BODY, SAMPLE_CAMERA
from pipelines.sample.flight import SampleFlight, generate_flight

__all__ = ["ACIS_CAMERA_TO_BODY", "SAMPLE_CAMERA", "SampleFlight", "generate_flight"]
