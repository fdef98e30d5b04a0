"""What a processing run applies to every frame: a filter chain, a detector and the fusion settings."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from pydantic import BaseModel, ValidationError

from iiw.pipelines import registry
from iiw.pipelines.enhance.chain import FilterChain
from iiw.pipelines.errors import ParameterError
from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.geometry.params import LocalizationParams
from iiw.pipelines.geometry.stereo import StereoParams
from iiw.pipelines.processing import FrameResult, Locator, process_frame

DEFAULT_DETECTOR = "baseline"
DEFAULT_GATE_M = 0.15
FUSION_METHODS = {"acis": "acis-duplicate-rejection", "iiw": "iiw-multiview"}


@dataclass(frozen=True)
class PipelineChoice:
    """The chain, detector and fusion a run uses, as a user gives them (names and raw parameters)."""

    detector: str = DEFAULT_DETECTOR
    params: dict[str, Any] = field(default_factory=dict)
    chain: tuple[dict[str, Any], ...] = ()
    gate_m: float = DEFAULT_GATE_M
    # False gives the ACIS rule exactly as published (the benchmark compares both).
    keep_same_frame_apart: bool = True
    # 'iiw': crack line, surface plane, covariance and multi-view fusion; 'acis': box centre and Algorithm 1.
    locator: Locator = "iiw"
    localization: dict[str, Any] = field(default_factory=dict)  # LocalizationParams; gate_m comes from above
    stereo: dict[str, Any] = field(default_factory=dict)  # StereoParams, for frames with a right image only

    def resolve(self) -> Pipeline:
        """The validated pipeline; ParameterError / UnknownPipelineError name what is wrong."""
        detector = registry.get("detector", self.detector)
        if self.locator not in FUSION_METHODS:
            raise ParameterError(f"locator must be one of {', '.join(FUSION_METHODS)}, not {self.locator!r}")
        return Pipeline(
            chain=FilterChain.of(list(self.chain)),
            detector=detector,
            detector_params=detector.validate(self.params),
            gate_m=self.gate_m,
            keep_same_frame_apart=self.keep_same_frame_apart,
            locator=self.locator,
            localization=_validated(LocalizationParams, {**self.localization, "gate_m": self.gate_m}, "localization"),
            stereo=_validated(StereoParams, self.stereo, "stereo"),
        )


def _validated(model: type[BaseModel], params: dict[str, Any], what: str) -> BaseModel:
    try:
        return model.model_validate(params)
    except ValidationError as error:
        problems = "; ".join(f"{'.'.join(str(p) for p in e['loc']) or 'params'}: {e['msg']}" for e in error.errors())
        raise ParameterError(f"{what}: {problems}") from None


@dataclass(frozen=True)
class Pipeline:
    """A validated PipelineChoice."""

    chain: FilterChain
    detector: registry.Entry
    detector_params: BaseModel
    gate_m: float
    keep_same_frame_apart: bool
    locator: Locator = "iiw"
    localization: LocalizationParams = field(default_factory=LocalizationParams)
    stereo: StereoParams = field(default_factory=StereoParams)

    def process(self, frame: Frame, *, camera: CameraModel) -> FrameResult:
        return process_frame(
            frame,
            camera=camera,
            chain=self.chain,
            detector=self.detector,
            detector_params=self.detector_params,
            locator=self.locator,
            localization=self.localization,
            stereo=self.stereo,
        )

    def provenance(self) -> dict[str, Any]:
        """Everything needed to repeat the run: each filter and the detector with full parameters and schemas."""
        return {
            "filters": self.chain.provenance(),
            "detector": {
                "name": self.detector.name,
                "params": self.detector_params.model_dump(),
                "schema": self.detector.schema(),
            },
            "fusion": {
                "method": FUSION_METHODS[self.locator],
                "gate_m": self.gate_m,
                "same_frame_kept_apart": self.keep_same_frame_apart,
            },
            "localization": {
                "locator": self.locator,
                "params": self.localization.model_dump(),
                "schema": LocalizationParams.model_json_schema(),
            },
            "stereo": {"params": self.stereo.model_dump(), "schema": StereoParams.model_json_schema()},
        }
