"""The frame policy on hand-built poses over a flat wall: a frame that adds nothing is skipped; new surface, finer
surface, a candidate wanting a view or a long gap make a frame processed. And the policy's driver
(FlightPipeline.select) decides and returns the same in frame order however its frames are processed."""

from __future__ import annotations

import random
import time
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np
import pytest

from iiw.pipelines import registry
from iiw.pipelines.errors import ParameterError
from iiw.pipelines.flight import PipelineChoice
from iiw.pipelines.frame_policy import FramePolicyParams, FrameSelector, PosedFrame
from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.geometry.backproject import Observation
from iiw.pipelines.processing import FrameResult

# A small pinhole camera: at 1 m it sees a 1.6 m x 1.2 m patch of the wall.
CAMERA = CameraModel(fx=100.0, fy=100.0, cx=80.0, cy=60.0, width=160, height=120)
WALL_Z_M = 2.0  # the wall is the plane z = 2 m; the camera looks along +z from z = WALL_Z_M - standoff


def frame_at(index: int, *, x: float = 0.0, y: float = 0.0, standoff: float = 1.0, fps: float = 30.0) -> PosedFrame:
    """A camera looking straight at the wall from (x, y) at `standoff` metres: every pixel's depth is the
    standoff."""
    pose = np.eye(4)
    pose[:3, 3] = (x, y, WALL_Z_M - standoff)
    depth = np.full((CAMERA.height, CAMERA.width), standoff, dtype=np.float32)
    return PosedFrame(index=index, timestamp=index / fps, depth=depth, body_to_world=pose)


def result_with(frame, positions: list[tuple[float, float, float]]) -> FrameResult:
    """A FrameResult whose located detections sit at the given world positions."""
    observations = tuple(
        Observation(
            position=np.array(p, dtype=float),
            camera_position=frame.body_to_world[:3, 3].copy(),
            depth_m=1.0,
            kind="crack",
            confidence=0.9,
            length_m=0.05,
            truncated=False,
        )
        for p in positions
    )
    return FrameResult(index=frame.index, detections=(), observations=observations)


def selector(**params) -> FrameSelector:
    return FrameSelector(FramePolicyParams(mode="coverage", **params), camera=CAMERA)


def test_a_static_camera_processes_its_first_frame_and_skips_the_repeats_until_the_gap_is_too_long():
    policy = selector(max_gap_frames=20, max_gap_s=100.0)
    decisions = [policy.decide(frame_at(i)) for i in range(25)]
    assert [i for i, d in enumerate(decisions) if d.process] == [0, 20]
    assert decisions[0].reason == "first frame"
    assert decisions[5].reason.startswith("adds nothing: 0% new surface")
    assert "20 frames since" in decisions[20].reason
    assert (policy.processed, policy.skipped) == (2, 23)
    # The gap in seconds too: at 1 frame/s, a 3 s limit processes every third frame.
    slow = selector(max_gap_s=3.0)
    assert [i for i in range(10) if slow.decide(frame_at(i, fps=1.0)).process] == [0, 3, 6, 9]


def test_a_frame_is_processed_when_enough_of_its_surface_is_new():
    # The camera sees 1.6 m of the wall across: sliding 0.1 m shows 6 % new surface, 0.5 m shows 31 %.
    policy = selector(min_new_surface=0.2)
    assert policy.decide(frame_at(0)).process
    small = policy.decide(frame_at(1, x=0.1))
    assert not small.process and small.reason.startswith("adds nothing")
    big = policy.decide(frame_at(2, x=0.5))
    assert big.process and big.reason.endswith("new surface")
    new_share = float(big.reason.split("%")[0])
    assert 25 <= new_share <= 37  # 0.5 / 1.6 = 31 %, give or take the 2 cm cells at the edge
    # Back where it started: everything there was seen.
    assert not policy.decide(frame_at(3, x=0.0)).process


def test_a_frame_is_processed_when_it_sees_the_surface_finer():
    policy = selector(resolution_gain=1.5)
    assert policy.decide(frame_at(0, standoff=1.8)).process
    # 1.8 -> 1.6 m is only 1.125 times finer, and its smaller patch was all seen.
    assert not policy.decide(frame_at(1, standoff=1.6)).process
    # 1.8 -> 1.0 m is 1.8 times finer than any processed view.
    closer = policy.decide(frame_at(2, standoff=1.0))
    assert closer.process and "finer" in closer.reason


def test_a_frame_that_adds_a_view_of_a_candidate_is_processed_until_it_has_enough_views():
    # view_angle_deg=0: every processed frame with the candidate in view is one more view, even from the same place.
    policy = selector(views_per_candidate=3, view_angle_deg=0.0, lag_frames=0, max_gap_frames=1000, max_gap_s=1000.0)
    first = frame_at(0)
    assert policy.decide(first).process
    policy.observe(first, result_with(first, [(0.1, 0.0, WALL_Z_M)]))  # a crack in view of the static camera
    decisions = [policy.decide(frame_at(i)) for i in range(1, 6)]
    # Frame 0 was its first view, frames 1 and 2 its second and third; then it has all it wants.
    assert [d.process for d in decisions] == [True, True, False, False, False]
    assert decisions[0].reason.startswith("candidate at [0.1, 0.0, 2.0] has 1 of 3 views")
    assert decisions[1].reason.startswith("candidate at [0.1, 0.0, 2.0] has 2 of 3 views")


def test_a_candidates_views_are_spaced_by_view_angle_and_a_frame_from_where_it_was_seen_is_skipped():
    policy = selector(views_per_candidate=3, view_angle_deg=4.0, lag_frames=0, max_gap_frames=1000, max_gap_s=1000.0)
    first = frame_at(0)
    assert policy.decide(first).process
    crack = (0.1, 0.0, WALL_Z_M)
    policy.observe(first, result_with(first, [crack]))
    # A camera that stays where the crack's first view was adds nothing.
    assert not policy.decide(frame_at(1)).process
    # Sliding 1 cm a frame at 1 m: the crack's direction is atan(0.1 - x) off the wall's normal, so the camera at
    # x = 0.07 m is 3.99 degrees from the first view (skipped), at 0.08 m 4.57 (processed: the second view), and
    # the third view must be 4 degrees past that one too: atan(0.1 - x) <= atan(0.02) - 4 degrees first holds at
    # x = 0.15 m. No frame here shows new surface (0.32 m of slide would) or finer surface.
    moving = {i: policy.decide(frame_at(i, x=0.01 * i)) for i in range(2, 21)}
    assert [i for i, d in moving.items() if d.process] == [8, 15]
    assert moving[8].reason.startswith("candidate at [0.1, 0.0, 2.0] has 1 of 3 views")
    assert moving[15].reason.startswith("candidate at [0.1, 0.0, 2.0] has 2 of 3 views")
    assert moving[7].reason.startswith("adds nothing")
    assert abs(np.degrees(np.arctan(0.1) - np.arctan(0.1 - 0.07)) - 3.99) < 0.01  # the angles the comment gives
    assert abs(np.degrees(np.arctan(0.1) - np.arctan(0.1 - 0.08)) - 4.57) < 0.01


def test_candidates_found_at_different_frames_ask_for_frames_no_closer_than_view_angle_to_the_last_that_saw_them():
    # Each frame's detection is a new candidate; were each candidate's views spaced only from its own, the
    # candidates found at frames 8, 15, ... would keep asking for the frames between the earlier ones' views.
    policy = selector(views_per_candidate=6, view_angle_deg=4.0, lag_frames=0, max_gap_frames=1000, max_gap_s=1000.0)
    processed = []
    for i in range(30):
        frame = frame_at(i, x=0.01 * i)
        if policy.decide(frame).process:
            processed.append(i)
            policy.observe(frame, result_with(frame, [(0.01 * i + 0.1, 0.0, WALL_Z_M)]))
    # The camera slides 1 cm a frame at 1 m, so 4 degrees from the crack ahead of it takes 7 to 8 frames: every
    # processed frame is that far from the one before it (the first candidate's rule), never closer.
    gaps = np.diff(processed)
    assert processed[0] == 0 and len(processed) >= 3
    assert gaps.min() >= 7, processed


def test_a_candidate_out_of_view_or_hidden_asks_for_nothing_and_repeats_are_one_candidate():
    # view_angle_deg=0: views from the static camera count, the candidates' visibility is what is tested here.
    policy = selector(views_per_candidate=5, view_angle_deg=0.0, lag_frames=0, max_gap_frames=1000, max_gap_s=1000.0)
    first = frame_at(0)
    policy.decide(first)
    # One crack 3 m to the side (out of view), one behind the wall (the wall hides it), twice the same one.
    policy.observe(first, result_with(first, [(3.0, 0.0, WALL_Z_M), (0.0, 0.0, WALL_Z_M + 0.5)]))
    assert not policy.decide(frame_at(1)).process
    # Found again later, twice within the candidate gate: one candidate, whose first view was frame 0.
    again = frame_at(2)
    policy.observe(again, result_with(again, [(0.2, 0.1, WALL_Z_M), (0.21, 0.1, WALL_Z_M)]))
    wanted = policy.decide(frame_at(3))
    assert wanted.process and wanted.reason.startswith("candidate at [0.2, 0.1, 2.0] has 1 of 5 views")
    assert "has 2 of 5 views" in policy.decide(frame_at(4)).reason


def test_a_result_steers_decisions_only_lag_frames_after_its_frame():
    policy = selector(views_per_candidate=10, view_angle_deg=0.0, lag_frames=3, max_gap_frames=1000, max_gap_s=1000.0)
    first = frame_at(0)
    policy.decide(first)
    policy.observe(first, result_with(first, [(0.0, 0.0, WALL_Z_M)]))
    assert policy.observe_due(3) == 0
    assert [policy.decide(frame_at(i)).process for i in range(1, 5)] == [False, False, True, True]


def test_every_frame_mode_and_frames_without_depth_are_always_processed():
    every = FrameSelector(FramePolicyParams(mode="every_frame"), camera=CAMERA)
    assert all(every.decide(frame_at(i)).process for i in range(5))
    policy = selector()
    policy.decide(frame_at(0))
    no_depth = PosedFrame(index=1, timestamp=0.1, depth=None, body_to_world=np.eye(4))
    assert policy.decide(no_depth) == policy.decide(no_depth)
    assert policy.decide(no_depth).reason == "no depth to judge its coverage by"


def test_the_policy_is_one_registry_entry_whose_schema_validates_and_is_stored_as_provenance():
    entry = registry.get("frame_policy", "frame_policy")
    properties = entry.schema()["properties"]
    assert properties["mode"]["enum"] == ["every_frame", "coverage"]
    assert properties["views_per_candidate"]["unit"] == "frames" and properties["candidate_gate_m"]["unit"] == "m"
    assert properties["view_angle_deg"]["unit"] == "deg" and properties["view_angle_deg"]["default"] == 4.0
    built = entry.run(CAMERA, {"mode": "coverage", "views_per_candidate": 4})
    assert isinstance(built, FrameSelector) and built.params.views_per_candidate == 4
    with pytest.raises(ParameterError, match="frame_policy 'frame_policy': min_new_surface"):
        entry.validate({"min_new_surface": 2.0})
    with pytest.raises(ParameterError, match="frame_policy: mode"):
        PipelineChoice(frame_policy={"mode": "sometimes"}).resolve()
    pipeline = PipelineChoice(frame_policy={"mode": "coverage", "lag_frames": 2}).resolve()
    stored = pipeline.provenance()["frame_policy"]
    assert stored["params"]["mode"] == "coverage" and stored["params"]["lag_frames"] == 2
    assert stored["schema"] == entry.schema()


def _flight(count: int) -> list[tuple[PosedFrame, Frame]]:
    """A camera sliding along the wall, then hovering: (posed frame, the frame to process)."""
    frames = []
    for i in range(count):
        posed = frame_at(i, x=min(i, 40) * 0.04)
        colour = np.zeros((CAMERA.height, CAMERA.width, 3), np.uint8)
        frames.append((posed, Frame(i, posed.timestamp, colour, posed.depth, posed.body_to_world)))
    return frames


def _found(frame: Frame) -> FrameResult:
    """A made-up detector: a crack every 0.3 m along the wall, seen from the frames whose centre is near it."""
    x = frame.body_to_world[0, 3]
    cracks = [(c, 0.0, WALL_Z_M) for c in np.arange(0.0, 2.0, 0.3) if abs(c - x) < 0.5]
    return result_with(frame, cracks)


def test_select_decides_and_returns_the_same_in_frame_order_whatever_order_the_results_arrive_in():
    pipeline = PipelineChoice(frame_policy={"mode": "coverage", "views_per_candidate": 4, "lag_frames": 4}).resolve()
    flight = _flight(70)

    def serial(frame: Frame) -> Future[FrameResult]:
        done: Future[FrameResult] = Future()
        done.set_result(_found(frame))
        return done

    def pick(submit):
        return [
            (item.index, decision, None if result is None else result.observations)
            for item, decision, result in pipeline.select(
                flight, camera=CAMERA, submit=submit, result_of=lambda result: result
            )
        ]

    in_order = pick(serial)
    rng = random.Random(3)
    with ThreadPoolExecutor(max_workers=4) as pool:

        def late(frame: Frame) -> FrameResult:
            time.sleep(rng.uniform(0.0, 0.02))  # results come back in any order
            return _found(frame)

        shuffled = pick(lambda frame: pool.submit(late, frame))
    assert [index for index, _, _ in in_order] == list(range(70))
    assert [(i, d) for i, d, _ in shuffled] == [(i, d) for i, d, _ in in_order]
    for (_, _, a), (_, _, b) in zip(shuffled, in_order, strict=True):
        assert (a is None) == (b is None)
        if a is not None:
            assert [o.position.tolist() for o in a] == [o.position.tolist() for o in b]
    processed = [i for i, d, _ in in_order if d.process]
    # Some frames of the hover at the end are skipped, and the candidates asked for views of their own.
    assert 10 < len(processed) < 60 and 69 not in processed
    assert any(d.reason.startswith("candidate") for _, d, _ in in_order)
