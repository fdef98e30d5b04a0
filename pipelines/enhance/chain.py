"""An ordered chain of registered filters, validated once and applied to a mono image or a stereo pair.

A chain is written as `[{"name": "high_frequency_emphasis", "params": {...}}, ...]` (the API body, the CLI's
--filter/--param, a flight's saved default); `FilterChain.of` validates every step against its registry schema.

Applying it to a mono image runs each filter on the image. Applied to a stereo pair (left and right images of a
rectified pair), a monoscopic filter runs on both images; a stereo filter (its registry entry lists the input
"right") receives the right image as the keyword `right` and returns a `StereoPair`, or one composed display
image (side-by-side, anaglyph, ...) after which the chain carries a mono image.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import BaseModel

from iiw.pipelines import registry
from iiw.pipelines.errors import ParameterError

RIGHT_INPUT = "right"


@dataclass(frozen=True)
class StereoPair:
    """Left and right images of a rectified stereo pair: same shape and dtype, (H, W, 3) RGB or (H, W) grey."""

    left: np.ndarray
    right: np.ndarray


@dataclass(frozen=True)
class FilterStep:
    """One validated step: the registry entry and its parameters."""

    entry: registry.Entry
    params: BaseModel

    @property
    def needs_right(self) -> bool:
        return RIGHT_INPUT in self.entry.inputs

    def provenance(self) -> dict[str, Any]:
        return {"name": self.entry.name, "params": self.params.model_dump(), "schema": self.entry.schema()}


@dataclass(frozen=True)
class FilterChain:
    """Filters applied in order; empty applies nothing."""

    steps: tuple[FilterStep, ...] = ()

    @classmethod
    def of(cls, spec: list[dict[str, Any]] | None) -> FilterChain:
        """Validate `spec` ([{"name": ..., "params": {...}}, ...]); errors name the step, its filter and parameter."""
        steps = []
        for position, item in enumerate(spec or []):
            if not isinstance(item, dict) or not isinstance(item.get("name"), str):
                raise ParameterError(f'chain step {position}: expected {{"name": ..., "params": {{...}}}}')
            unknown = set(item) - {"name", "params"}
            if unknown:
                raise ParameterError(f"chain step {position}: unknown key(s) {', '.join(sorted(unknown))}")
            entry = registry.get("filter", item["name"])
            try:
                params = entry.validate(item.get("params"))
            except ParameterError as error:
                raise ParameterError(f"chain step {position}: {error}") from None
            steps.append(FilterStep(entry, params))
        return cls(tuple(steps))

    @property
    def needs_right(self) -> bool:
        """True when a step needs the right image of a stereo pair."""
        return any(step.needs_right for step in self.steps)

    def spec(self) -> list[dict[str, Any]]:
        """The chain as `of` reads it, with every parameter explicit."""
        return [{"name": s.entry.name, "params": s.params.model_dump()} for s in self.steps]

    def provenance(self) -> list[dict[str, Any]]:
        """Each step's name, full parameters and schema, as stored with every result."""
        return [step.provenance() for step in self.steps]

    def apply(self, image: np.ndarray, *, right: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """(enhanced image, enhanced right image or None). `image` and `right` are not modified.

        A stereo step on a frame without a right image raises ParameterError naming the filter.
        """
        for step in self.steps:
            if not step.needs_right:
                image = step.entry.run(image, step.params)
                right = None if right is None else step.entry.run(right, step.params)
                continue
            if right is None:
                raise ParameterError(
                    f"filter {step.entry.name!r} needs a stereo pair, and this frame has no right image"
                )
            result = step.entry.run(image, step.params, right=right)
            if isinstance(result, StereoPair):
                image, right = result.left, result.right
            else:
                image, right = result, None
        return image, right
