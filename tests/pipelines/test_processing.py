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


RIVET_CENTRES = [(60.25, 50.5, 8.0), (150.0, 100.75, 6.0), (240.5, 150.25, 10.0)]
RIVET_CAMERA = CameraModel(fx=200.0, fy=200.0, cx=150.0, cy=100.0, width=300, height=200)


def _riveted_frame(depth: np.ndarray | None) -> Frame:
    """A 300x200 bright panel with dark rivet heads (antialiased discs at RIVET_CENTRES, 1/16 px precision)."""
    grey = np.full((200, 300), 150, np.uint8)
    for x, y, r in RIVET_CENTRES:
        cv2.circle(grey, (round(x * 16), round(y * 16)), round(r * 16), 90, -1, cv2.LINE_AA, 4)
    grey = cv2.GaussianBlur(grey, (0, 0), 0.7)
    return Frame(index=0, timestamp=0.0, colour=np.dstack([grey] * 3), depth=depth, body_to_world=np.eye(4))


def test_the_iiw_detectors_rivets_are_located_from_depth_and_other_detectors_see_none():
    iiw = registry.get("detector", "iiw")
    frame = _riveted_frame(np.full((200, 300), 0.8, np.float32))
    result = process_frame(
        frame, camera=RIVET_CAMERA, chain=FilterChain.of([]), detector=iiw, detector_params=iiw.validate({})
    )
    assert len(result.rivets) == len(RIVET_CENTRES)
    for x, y, r in RIVET_CENTRES:
        seen = min(result.rivets, key=lambda s: np.hypot(s.x - x, s.y - y))
        assert np.hypot(seen.x - x, seen.y - y) < 0.3 and abs(seen.radius_px - r) < 1.0
        # Back-projected by hand at 0.8 m: x = (u - cx) z / fx, y = (v - cy) z / fy; the head's box is centred
        # on the rounded centre, so within 0.8 px (3.2 mm at 0.8 m / 200 px).
        expected = [(x - 150.0) * 0.8 / 200.0, (y - 100.0) * 0.8 / 200.0, 0.8]
        assert seen.observation.kind == "rivet"
        assert np.allclose(seen.observation.position, expected, atol=0.0033), (seen, expected)
    without_depth = process_frame(
        _riveted_frame(None),
        camera=RIVET_CAMERA,
        chain=FilterChain.of([]),
        detector=iiw,
        detector_params=iiw.validate({}),
    )
    assert len(without_depth.rivets) == len(RIVET_CENTRES)
    assert all(s.observation is None for s in without_depth.rivets)
    baseline = process_frame(
        frame, camera=RIVET_CAMERA, chain=FilterChain.of([]), detector=BASELINE, detector_params=BASELINE.validate({})
    )
    assert baseline.rivets == ()


def test_a_detector_given_another_detectors_parameters_is_refused():
    with pytest.raises(ParameterError, match="'baseline' takes BaselineParams, not IIWParams"):
        process_frame(
            _frame(None),
            camera=CAMERA,
            chain=FilterChain.of([]),
            detector=BASELINE,
            detector_params=registry.get("detector", "iiw").validate({}),
        )
