"""A flight's processing, from frames to findings. Pure: no database, no files.

A FlightPipeline (built by PipelineChoice.resolve) puts every frame through the per-frame step
(pipelines.processing.process_frame) and fuses the located detections into findings, and the rivet sightings into
rivets, with the fusion method its locator calls for. Ingest, re-processing runs, live sessions and the Dask
executor all use it, in one of three modes:

- whole flight: `run(frames, camera=...)`, the frames its frame policy (pipelines.frame_policy) picks; `select`
  is the same in frame order for a caller that processes the picked frames elsewhere (ingest's worker processes);
- chunked (Dask): each worker calls `process_chunk(chunk, camera=...)`, the coordinator `fuse(results)`;
- incremental (live): `incremental()` gives an IncrementalFlight whose `add_frame` returns what each frame changed,
  every finding keeping its key while it exists, and whose `settle()` is `fuse` over the frames so far.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field, replace
from typing import Any, Literal, TypeVar

import numpy as np
from pydantic import BaseModel, ValidationError

from iiw.pipelines import registry
from iiw.pipelines.enhance.chain import FilterChain
from iiw.pipelines.errors import ParameterError
from iiw.pipelines.evidence import Assessment, assess_findings
from iiw.pipelines.frame_policy import FrameDecision, FramePolicyParams, FrameSelector, PosedDepth
from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.fusion.acis import Cluster, fuse_observations
from iiw.pipelines.fusion.incremental import CrackFusion
from iiw.pipelines.fusion.multiview import CrackJoiner, FusedCrack
from iiw.pipelines.geometry.backproject import Observation
from iiw.pipelines.geometry.params import LocalizationParams, Locator
from iiw.pipelines.geometry.stereo import StereoParams
from iiw.pipelines.processing import FrameResult, process_frame

DEFAULT_DETECTOR = "baseline"
FusionMethod = Literal["multiview", "acis"]
# Each locator's observations are fused the one way they suit: crack lines with covariance across views, box
# centres by ACIS duplicate rejection.
FUSION_METHODS: dict[Locator, FusionMethod] = {"crack_line": "multiview", "box_centre": "acis"}
# Rivets sit 25-30 mm apart along a row: sightings closer than this in the world are one rivet.
RIVET_GATE_M = 0.008

# Where a detection (or rivet sighting) came from: (position of its frame in the results, its index there).
Source = tuple[int, int]


@dataclass(frozen=True)
class PipelineChoice:
    """The chain, detector and localization a run uses, as a user gives them (names and raw parameters).

    localization: LocalizationParams (locator, gates, fusion rules); missing ones take the model's defaults.
    stereo: StereoParams, for frames with a right image and no depth.
    frame_policy: FramePolicyParams, which frames are processed.
    """

    detector: str = DEFAULT_DETECTOR
    params: dict[str, Any] = field(default_factory=dict)
    chain: tuple[dict[str, Any], ...] = ()
    localization: dict[str, Any] = field(default_factory=dict)
    stereo: dict[str, Any] = field(default_factory=dict)
    frame_policy: dict[str, Any] = field(default_factory=dict)

    def resolve(self) -> FlightPipeline:
        """The validated pipeline; ParameterError / UnknownPipelineError name what is wrong."""
        detector = registry.get("detector", self.detector)
        return FlightPipeline(
            chain=FilterChain.of(list(self.chain)),
            detector=detector,
            detector_params=detector.validate(self.params),
            localization=_validated(LocalizationParams, self.localization, "localization"),
            stereo=_validated(StereoParams, self.stereo, "stereo"),
            frame_policy=_validated(FramePolicyParams, self.frame_policy, "frame_policy"),
        )


_Params = TypeVar("_Params", bound=BaseModel)
_Item = TypeVar("_Item")
_Outcome = TypeVar("_Outcome")


def _itself(result: FrameResult) -> FrameResult:
    return result


def _validated(model: type[_Params], params: dict[str, Any], what: str) -> _Params:
    try:
        return model.model_validate(params)
    except ValidationError as error:
        problems = "; ".join(f"{'.'.join(str(p) for p in e['loc']) or 'params'}: {e['msg']}" for e in error.errors())
        raise ParameterError(f"{what}: {problems}") from None


@dataclass(frozen=True)
class FusedRivet:
    """One rivet: its (3,) world position in metres (None for a sighting without depth, which stays alone) and
    the Sources of its sightings (indices into FrameResult.rivets)."""

    position: np.ndarray | None
    sightings: tuple[Source, ...]


@dataclass(frozen=True)
class FlightFindings:
    """What fusion made of a flight's frame results.

    observations: every located detection, frames in order; frames: the frame index of each; sources: the
    Source of each. findings: FusedCrack (multiview) or Cluster (acis), in order of their first observation;
    their members index observations. rivets: the fused rivet sightings. assessments: each finding's evidence
    and calibrated confidence (pipelines.evidence), in the order of findings; empty when a frame result carries
    no FrameView to judge the frames by.
    """

    observations: tuple[Observation, ...]
    frames: tuple[int, ...]
    sources: tuple[Source, ...]
    findings: tuple[FusedCrack | Cluster, ...]
    rivets: tuple[FusedRivet, ...]
    assessments: tuple[Assessment, ...] = ()

    def detections_of(self, finding: FusedCrack | Cluster) -> list[Source]:
        """The Sources of a finding's detections, in the order of its members."""
        return [self.sources[m] for m in finding.members]

    def assessment_of(self, finding: FusedCrack | Cluster) -> Assessment | None:
        """The finding's Assessment (one of `findings`, by identity), None when the findings were not assessed."""
        if not self.assessments:
            return None
        return self.assessments[next(i for i, f in enumerate(self.findings) if f is finding)]


@dataclass(frozen=True)
class FlightPipeline:
    """A validated PipelineChoice: the filter chain, the detector with its parameters, localization (locator,
    gates, fusion rules), stereo matching and the frame policy."""

    chain: FilterChain
    detector: registry.Entry
    detector_params: BaseModel
    localization: LocalizationParams = field(default_factory=LocalizationParams)
    stereo: StereoParams = field(default_factory=StereoParams)
    frame_policy: FramePolicyParams = field(default_factory=FramePolicyParams)

    @property
    def fusion_method(self) -> FusionMethod:
        return FUSION_METHODS[self.localization.locator]

    def process(self, frame: Frame, *, camera: CameraModel) -> FrameResult:
        """One frame through the chain, the detector and the locator."""
        return process_frame(
            frame,
            camera=camera,
            chain=self.chain,
            detector=self.detector,
            detector_params=self.detector_params,
            locator=self.localization.locator,
            localization=self.localization,
            stereo=self.stereo,
        )

    def process_chunk(self, frames: Iterable[Frame], *, camera: CameraModel) -> list[FrameResult]:
        """Chunked mode, a worker's share: each frame's result, in order; `fuse` them all on the coordinator."""
        return [self.process(frame, camera=camera) for frame in frames]

    def run(self, frames: Iterable[Frame], *, camera: CameraModel) -> tuple[list[FrameResult], FlightFindings]:
        """A whole flight: the result of each frame the frame policy picks, in order, and their fusion."""
        results = self.picked_results(frames, camera=camera)
        return results, self.fuse(results)

    def picked_results(self, frames: Iterable[Frame], *, camera: CameraModel) -> list[FrameResult]:
        """The result of each frame of a flight that the frame policy picks, in order, processed one by one."""

        def process(frame: Frame) -> Future[FrameResult]:
            done: Future[FrameResult] = Future()
            done.set_result(self.process(frame, camera=camera))
            return done

        picked = self.select(((frame, frame) for frame in frames), camera=camera, submit=process, result_of=_itself)
        return [result for _, _, result in picked if result is not None]

    def select(
        self,
        frames: Iterable[tuple[PosedDepth, _Item]],
        *,
        camera: CameraModel,
        submit: Callable[[_Item], Future[_Outcome]],
        result_of: Callable[[_Outcome], FrameResult],
    ) -> Iterator[tuple[_Item, FrameDecision, _Outcome | None]]:
        """The frame policy over a flight, with the picked frames processed by `submit` (in parallel, if it likes).

        frames: (frame, item) in frame order; the frame (a Frame or PosedFrame) is what the policy decides by, the
        item what `submit` takes to process it. submit: starts processing an item, returns its Future; result_of:
        the FrameResult in the outcome. Yields (item, decision, outcome or None for a skipped frame) in frame order.
        Each decision waits for the outcomes the policy must have observed first (FrameSelector.observe_due), so
        the decisions, and the outcomes, are the same however `submit` runs; at most lag_frames frames are in
        flight.
        """
        selector = FrameSelector(self.frame_policy, camera=camera)
        waiting: deque[tuple[PosedDepth, _Item, FrameDecision, Future[_Outcome] | None]] = deque()

        def oldest() -> tuple[_Item, FrameDecision, _Outcome | None]:
            frame, item, decision, future = waiting.popleft()
            if future is None:
                return item, decision, None
            outcome = future.result()
            selector.observe(frame, result_of(outcome))
            return item, decision, outcome

        for frame, item in frames:
            due = selector.observe_due(frame.index)
            while waiting and waiting[0][0].index <= due:
                yield oldest()
            decision = selector.decide(frame)
            waiting.append((frame, item, decision, submit(item) if decision.process else None))
        while waiting:
            yield oldest()

    def fuse(self, results: Sequence[FrameResult]) -> FlightFindings:
        """Fuse the located detections and the rivet sightings of `results` (frames in order) into findings and
        rivets, and judge each finding by its evidence over the flight's frames (its calibrated confidence)."""
        fusion = self.fusion()
        for result in results:
            fusion.add(result)
        return fusion.finish()

    def fusion(self) -> FlightFusion:
        """`fuse` in steps, for frame results that arrive one by one (an ingest's)."""
        return FlightFusion(self)

    def incremental(self) -> IncrementalFlight:
        """Incremental mode (live sessions); needs multi-view fusion (locator 'crack_line')."""
        return IncrementalFlight(self)

    def provenance(self) -> dict[str, Any]:
        """Everything needed to repeat the run: each filter and the detector with full parameters and schemas,
        localization and fusion, stereo matching."""
        return {
            "filters": self.chain.provenance(),
            "detector": {
                "name": self.detector.name,
                "params": self.detector_params.model_dump(),
                "schema": self.detector.schema(),
            },
            "fusion": {
                "method": self.fusion_method,
                "gate_m": self.localization.gate_m,
                "same_frame_kept_apart": self.localization.keep_same_frame_apart,
            },
            "localization": {
                "locator": self.localization.locator,
                "params": self.localization.model_dump(),
                "schema": LocalizationParams.model_json_schema(),
            },
            "stereo": {"params": self.stereo.model_dump(), "schema": StereoParams.model_json_schema()},
            "frame_policy": {
                "params": self.frame_policy.model_dump(),
                "schema": FramePolicyParams.model_json_schema(),
            },
        }


class FlightFusion:
    """FlightPipeline.fuse over frame results added one by one, in frame order: multi-view fusion joins each
    frame's observations to the findings as it comes (CrackJoiner), so that what is left when the flight ends is
    merging the findings that drifted together, the evidence and the rivets. `finish`, once, gives what `fuse`
    of the same results gives. results: those added (what the evidence and the rivets are taken from)."""

    def __init__(self, pipeline: FlightPipeline):
        self.pipeline = pipeline
        self.results: list[FrameResult] = []
        self._located: list[tuple[Source, Observation, int]] = []
        params = pipeline.localization
        self._joiner = (
            CrackJoiner(
                gate_m=params.gate_m,
                shape_gate_m=params.shape_gate_m,
                depth_gate_m=params.depth_gate_m,
                keep_frames_apart=params.keep_same_frame_apart,
            )
            if pipeline.fusion_method == "multiview"
            else None
        )

    def add(self, result: FrameResult) -> None:
        """The next frame's result (its detections may be left out: fusion reads observations, rivets, views)."""
        position = len(self.results)
        self.results.append(result)
        located = [
            ((position, number), observation, result.index)
            for number, observation in enumerate(result.observations)
            if observation is not None
        ]
        self._located.extend(located)
        if self._joiner is not None:
            self._joiner.join([o for _, o, _ in located], frames=[result.index] * len(located))

    def finish(self) -> FlightFindings:
        """The flight's findings, their assessments and its rivets, from every result added."""
        params = self.pipeline.localization
        observations = tuple(observation for _, observation, _ in self._located)
        frames = tuple(index for _, _, index in self._located)
        if self._joiner is not None:
            findings: tuple[FusedCrack | Cluster, ...] = tuple(self._joiner.finish())
        else:
            apart = frames if params.keep_same_frame_apart else None
            findings = tuple(fuse_observations(observations, gate_m=params.gate_m, frames=apart))
        views = [result.view for result in self.results if result.view is not None]
        assessments = (
            ()
            if len(views) < len(self.results)
            else tuple(assess_findings(findings, observations=observations, frames=frames, views=views, params=params))
        )
        return FlightFindings(
            observations=observations,
            frames=frames,
            sources=tuple(source for source, _, _ in self._located),
            findings=findings,
            rivets=tuple(_fuse_rivets(self.results)),
            assessments=assessments,
        )


def _fuse_rivets(results: Sequence[FrameResult]) -> list[FusedRivet]:
    """Located sightings fused across frames (one per frame at most); each one without depth alone."""
    located: list[tuple[int, int, int]] = []
    unlocated: list[tuple[int, int, int]] = []
    observations: list[Observation] = []  # of the located sightings, in order
    for position, result in enumerate(results):
        for number, sighting in enumerate(result.rivets):
            if sighting.observation is None:
                unlocated.append((position, number, result.index))
            else:
                located.append((position, number, result.index))
                observations.append(sighting.observation)
    clusters = fuse_observations(observations, gate_m=RIVET_GATE_M, frames=[index for _, _, index in located])
    rivets = [
        FusedRivet(position=cluster.position, sightings=tuple(located[m][:2] for m in cluster.members))
        for cluster in clusters
    ]
    return rivets + [FusedRivet(position=None, sightings=((p, n),)) for p, n, _ in unlocated]


@dataclass(frozen=True)
class FrameUpdate:
    """What one frame added to an IncrementalFlight.

    result: the frame's FrameResult. fused: the indices of its detections that joined the fusion (those located),
    in order. changed: key -> finding, for the findings the frame created or changed. removed: keys of findings
    merged into another one (which is in `changed`). A finding's key is its first observation's index (in the
    order of `fused` over all frames so far) and stays its key while the finding exists.
    """

    result: FrameResult
    fused: tuple[int, ...]
    changed: dict[int, FusedCrack]
    removed: set[int]


class IncrementalFlight:
    """A FlightPipeline fed one frame at a time (live sessions): each frame's observations join the findings so
    far (pipelines.fusion.incremental), so a frame costs the same late in a long flight as at its start.
    `settle()` is FlightPipeline.fuse over every frame so far: what an ingest of the same frames finds."""

    def __init__(self, pipeline: FlightPipeline):
        if pipeline.fusion_method != "multiview":
            raise ParameterError(
                "live sessions fuse findings frame by frame with multi-view fusion: the locator must be 'crack_line'"
            )
        params = pipeline.localization
        self.pipeline = pipeline
        # Kept for settle(), without the stereo depth maps, which would make a long flight's memory grow by one
        # depth image a frame.
        self._results: list[FrameResult] = []
        self._fusion = CrackFusion(
            gate_m=params.gate_m,
            shape_gate_m=params.shape_gate_m,
            depth_gate_m=params.depth_gate_m,
            keep_same_frame_apart=params.keep_same_frame_apart,
        )

    @property
    def findings(self) -> list[FusedCrack]:
        """The findings so far, in order of their keys."""
        return self._fusion.findings

    @property
    def results(self) -> list[FrameResult]:
        """Every frame's result so far, in order (without stereo depth); FlightFindings' Sources index them."""
        return list(self._results)

    def add_frame(self, frame: Frame, *, camera: CameraModel) -> FrameUpdate:
        """Process `frame` (the flight's next one) and fuse its located detections into the findings."""
        return self.add_result(self.pipeline.process(frame, camera=camera))

    def add_result(self, result: FrameResult) -> FrameUpdate:
        """Fuse the located detections of `result` (`pipeline.process` of the flight's next processed frame, done
        anywhere: live sessions process frames in parallel and add their results in frame order)."""
        located = [
            (number, observation) for number, observation in enumerate(result.observations) if observation is not None
        ]
        fused = tuple(number for number, _ in located)
        update = self._fusion.add_frame([observation for _, observation in located], frame=result.index)
        self._results.append(replace(result, stereo_depth=None))
        return FrameUpdate(result=result, fused=fused, changed=update.changed, removed=update.removed)

    def settle(self) -> FlightFindings:
        return self.pipeline.fuse(self._results)
