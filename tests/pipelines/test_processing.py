"""The per-frame processing step: chain, detector, location; and the chain's validation."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from iiw.pipelines import registry
from iiw.pipelines.enhance.chain import FilterChain
from iiw.pipelines.errors import ParameterError, UnknownPipelineError
from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.processing import process_frame

CAMERA = CameraModel(fx=100.0, fy=100.0, cx=48.0, cy=48.0, width=96, height=96)
BASELINE = registry.get("detector", "baseline")


def _frame(depth: np.ndarray | None, right: np.ndarray | None = None) -> Frame:
    """A 96x96 grey surface with one dark crack from (30, 40) to (60, 52)."""
    image = np.full((96, 96, 3), 170, np.uint8)
    cv2.line(image, (30, 40), (60, 52), (90, 90, 90), 2)
    return Frame(index=3, timestamp=0.1, colour=image, depth=depth, body_to_world=np.eye(4), right=right)


def _process(frame: Frame, chain: list[dict]) -> object:
    return process_frame(
        frame, camera=CAMERA, chain=FilterChain.of(chain), detector=BASELINE, detector_params=BASELINE.validate({})
    )


def test_a_crack_is_detected_on_the_enhanced_image_and_located_from_depth():
    result = _process(_frame(np.full((96, 96), 1.5, np.float32)), [{"name": "high_frequency_emphasis"}])
    assert result.index == 3
    (detection,) = result.detections
    (observation,) = result.observations
    x0, y0, x1, y1 = detection.bbox
    assert x0 <= 30 and x1 > 60 and y0 <= 40 and y1 > 52
    # The crack's midpoint (45, 46) back-projected at 1.5 m by hand: x = (u - cx) z / fx, y = (v - cy) z / fy,
    # camera = world; within a third of a pixel (5 mm at 1.5 m / 100 px).
    assert np.allclose(observation.position, [(45 - 48) * 1.5 / 100, (46 - 48) * 1.5 / 100, 1.5], atol=0.005)


def test_without_depth_every_detection_has_no_observation():
    result = _process(_frame(None), [])
    assert len(result.detections) == 1 and result.observations == (None,)


def test_a_stereo_filter_on_a_mono_frame_is_named():
    with pytest.raises(ParameterError, match="'stereo_emphasis' needs a stereo pair"):
        _process(_frame(None), [{"name": "stereo_emphasis"}])


def test_a_chain_that_changes_the_frame_size_cannot_be_processed():
    frame = _frame(None, right=_frame(None).colour)
    with pytest.raises(ParameterError, match="must keep the frame's size"):
        _process(frame, [{"name": "stereo_view", "params": {"mode": "side_by_side"}}])


@pytest.mark.parametrize(
    "spec, message",
    [
        (
            [{"name": "high_frequency_emphasis", "params": {"high_pass_gain": 99}}],
            r"chain step 0: filter 'high_frequency_emphasis': high_pass_gain: Input should be less than or equal to 10",
        ),
        ([{"name": "clahe"}, {"name": "clahe", "params": {"tile": 3}}], r"chain step 1: .*tile: Extra inputs"),
        ([{"name": "clahe", "parms": {}}], r"chain step 0: unknown key\(s\) parms"),
        (["clahe"], r"chain step 0: expected"),
    ],
)
def test_chain_errors_name_the_step_and_parameter(spec, message):
    with pytest.raises(ParameterError, match=message):
        FilterChain.of(spec)


def test_an_unknown_filter_lists_the_known_ones():
    with pytest.raises(UnknownPipelineError, match="no filter named 'blur' .*high_frequency_emphasis"):
        FilterChain.of([{"name": "blur"}])


def test_a_chain_spec_round_trips_with_every_parameter_explicit():
    chain = FilterChain.of([{"name": "unsharp_mask", "params": {"amount": 2}}])
    assert chain.spec() == [{"name": "unsharp_mask", "params": {"amount": 2.0, "radius_px": 2.0, "threshold": 0.0}}]
    assert FilterChain.of(chain.spec()) == chain
    assert chain.provenance()[0]["schema"]["properties"]["amount"]["maximum"] == 5.0
