"""The single list of filters, detectors and frame policies. The API, the browser's sliders and stored provenance all
read it."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

from pydantic import BaseModel, ValidationError

from iiw.pipelines.errors import ParameterError, UnknownPipelineError

Kind = Literal["filter", "detector", "frame_policy"]


@dataclass(frozen=True)
class Entry:
    """A registered pipeline function with its parameter model.

    The function takes the image first, then keyword-only `params`, an instance of `params_model` (validated,
    so the function never re-checks ranges), and any further images it needs besides the first, named in
    `inputs` (a stereo filter's "right"). A filter returns an image; a detector a DetectorOutput. A frame policy
    takes the flight's CameraModel instead of an image and returns a FrameSelector (pipelines.frame_policy).
    """

    kind: Kind
    name: str
    params_model: type[BaseModel]
    function: Callable[..., Any]
    summary: str
    inputs: tuple[str, ...] = ()

    def schema(self) -> dict[str, Any]:
        """JSON schema of the parameters (with slider step and unit), as served to the API and browser."""
        return self.params_model.model_json_schema()

    def validate(self, params: dict[str, Any] | None) -> BaseModel:
        """Validated parameters; unknown keys or out-of-range values raise ParameterError."""
        try:
            return self.params_model.model_validate(params or {})
        except ValidationError as error:
            problems = "; ".join(
                f"{'.'.join(str(p) for p in e['loc']) or 'params'}: {e['msg']}{self._range(e['loc'])}"
                for e in error.errors()
            )
            raise ParameterError(f"{self.kind} {self.name!r}: {problems}") from None

    def _range(self, loc: tuple) -> str:
        """' (range LOW to HIGH[ unit])' for a bounded parameter, so an error says what would be accepted."""
        field = self.schema().get("properties", {}).get(loc[0] if loc else "", {})
        if "minimum" not in field or "maximum" not in field:
            return ""
        unit = f" {field['unit']}" if field.get("unit") else ""
        return f" (range {field['minimum']} to {field['maximum']}{unit})"

    def run(self, image: Any, params: dict[str, Any] | BaseModel | None = None, **inputs: Any) -> Any:
        """Call the function on `image` with `params` (a dict is validated first) and any extra keyword inputs.

        A model of another type than `params_model` raises ParameterError.
        """
        if isinstance(params, BaseModel) and type(params) is not self.params_model:
            raise ParameterError(
                f"{self.kind} {self.name!r} takes {self.params_model.__name__}, not {type(params).__name__}"
            )
        model = params if isinstance(params, BaseModel) else self.validate(params)
        return self.function(image, params=model, **inputs)


_ENTRIES: dict[tuple[str, str], Entry] = {}


def register(
    kind: Kind, name: str, params_model: type[BaseModel], *, inputs: tuple[str, ...] = ()
) -> Callable[[Callable], Callable]:
    """Decorator: add a filter or detector to the registry under `name` (`inputs`: see Entry)."""

    def decorate(function: Callable) -> Callable:
        if (kind, name) in _ENTRIES:
            raise ValueError(f"{kind} {name!r} is registered twice")
        # A misspelt parameter must be an error, not silently ignored: the model itself has to forbid extras.
        if params_model.model_config.get("extra") != "forbid":
            raise ValueError(f"{params_model.__name__} must set model_config = ConfigDict(extra='forbid')")
        keywords = [p.name for p in inspect.signature(function).parameters.values() if p.kind is p.KEYWORD_ONLY]
        if sorted(keywords) != sorted(("params", *inputs)):
            raise ValueError(
                f"{function.__name__} must take keyword-only params and the inputs {list(inputs)}, not {keywords}"
            )
        summary = (function.__doc__ or "").strip().splitlines()[0] if function.__doc__ else name
        _ENTRIES[(kind, name)] = Entry(kind, name, params_model, function, summary, tuple(inputs))
        return function

    return decorate


def _load_builtin() -> None:
    # Importing the modules runs their @register lines.
    import iiw.pipelines.detect  # noqa: F401
    import iiw.pipelines.enhance  # noqa: F401
    import iiw.pipelines.frame_policy  # noqa: F401


def get(kind: Kind, name: str) -> Entry:
    """The entry registered under (kind, name); UnknownPipelineError lists the known names otherwise."""
    _load_builtin()
    try:
        return _ENTRIES[(kind, name)]
    except KeyError:
        known = ", ".join(sorted(n for k, n in _ENTRIES if k == kind)) or "none"
        raise UnknownPipelineError(f"no {kind} named {name!r} (known: {known})") from None


def entries(kind: Kind | None = None) -> list[Entry]:
    """All registered entries, optionally of one kind, sorted by kind then name."""
    _load_builtin()
    return sorted((e for e in _ENTRIES.values() if kind in (None, e.kind)), key=lambda e: (e.kind, e.name))
