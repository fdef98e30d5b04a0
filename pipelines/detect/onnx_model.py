"""Loading ONNX models for the neural detectors: one cached onnxruntime session per file, its metadata, its input.

Metadata comes from the model's own metadata properties (what Ultralytics and IIW's training write: `imgsz`
as "[h, w]", `names` as "{0: 'crack', ...}") or, for exports without them, a sidecar JSON beside the model
(same name, .json: {"imgsz": [h, w] or n, "names": [...] or {...}}); the sidecar wins where both are given.
"""

from __future__ import annotations

import ast
import json
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Annotated

import numpy as np
import onnxruntime
from pydantic import AfterValidator, WithJsonSchema

from iiw.pipelines.errors import PipelineError
from iiw.pipelines.images import require_image, to_rgb_uint8

SHIPPED_MODELS = Path(__file__).resolve().parent.parent / "models"
# What a detector's `model` parameter may be: '' (the shipped default) or the file name of a model in one of the
# model folders, never a path; a name is looked up by listing the folders, so nothing outside them is touched.
MODEL_NAME_PATTERN = r"^([A-Za-z0-9_-][A-Za-z0-9_.-]{0,127}\.onnx)?$"
_own_folders: tuple[Path, ...] = ()


class ModelError(PipelineError):
    """A model file is missing, unreadable or does not fit the detector: names the file and what is wrong."""

    def __init__(self, path: str | Path, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"model {self.path}: {problem}")


@dataclass(frozen=True)
class LoadedModel:
    """An onnxruntime session with what the detectors need to know about its input and metadata.

    input_hw: (height, width) of a fixed-size input, or None where the model takes any size.
    metadata: the merged metadata properties and sidecar entries, values as parsed Python objects where they
    parse (lists, dicts, numbers), else strings.
    """

    path: Path
    session: onnxruntime.InferenceSession
    input_name: str
    input_hw: tuple[int, int] | None
    metadata: dict

    def run(self, batch: np.ndarray) -> list[np.ndarray]:
        """All outputs for a (1, 3, H, W) float32 batch; a failure inside the model becomes a ModelError."""
        try:
            return self.session.run(None, {self.input_name: batch})
        except Exception as error:  # onnxruntime raises its own untyped errors
            raise ModelError(self.path, f"inference failed on a {tuple(batch.shape)} input: {error}") from None


def use_model_folders(*folders: Path) -> None:
    """The folders of the user's own models, searched (in order) before the shipped ones; the server sets them
    from its settings (IIW_MODELS_DIR) when it starts, since pipelines/ reads no settings."""
    global _own_folders
    _own_folders = tuple(Path(folder) for folder in folders)


def known_models() -> dict[str, Path]:
    """Model name -> file, for every .onnx file directly in the model folders (the first folder holding a name
    wins); a file that is a symbolic link out of its folder is left out."""
    found: dict[str, Path] = {}
    for folder in (*_own_folders, SHIPPED_MODELS):
        if not folder.is_dir():
            continue
        for path in sorted(folder.glob("*.onnx")):
            if path.is_file() and path.resolve().is_relative_to(folder.resolve()):
                found.setdefault(path.name, path)
    return found


def check_model_name(model: str) -> str:
    """`model` when it is '' or a known model's name; ValueError listing the known names otherwise (a path is
    never looked at: the names come from listing the model folders)."""
    if model and (re.fullmatch(MODEL_NAME_PATTERN, model) is None or model not in known_models()):
        raise ValueError(f"no model named {model!r}; known models: {', '.join(known_models()) or 'none'}")
    return model


# A detector's `model` parameter: the schema shows the pattern, validation checks the name against the folders.
ModelName = Annotated[
    str, AfterValidator(check_model_name), WithJsonSchema({"type": "string", "pattern": MODEL_NAME_PATTERN})
]


def resolve_model_path(model: str, default_name: str) -> Path:
    """The model file a detector's `model` parameter names: a known model's name, or '' for the shipped
    `default_name`."""
    path = known_models().get(model) if model else SHIPPED_MODELS / default_name
    if path is None:
        raise ModelError(model, f"is not a known model ({', '.join(known_models()) or 'none'})")
    if not path.is_file():
        raise ModelError(path, "no such file")
    return path


def load_model(path: Path, *, threads: int) -> LoadedModel:
    """The cached session for `path` with `threads` intra-op threads (reloaded when it or its sidecar changes)."""
    return _load(path.resolve(), _version(path), _version(path.with_suffix(".json")), threads)


def _version(path: Path) -> tuple[int, int] | None:
    return (path.stat().st_mtime_ns, path.stat().st_size) if path.is_file() else None


@lru_cache(maxsize=8)
def _load(path: Path, _model_version: tuple, _sidecar_version: tuple | None, threads: int) -> LoadedModel:
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    options.log_severity_level = 3
    try:
        session = onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    except Exception as error:  # onnxruntime raises its own untyped errors
        first_line = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise ModelError(path, f"not a loadable ONNX model ({first_line})") from None
    inputs = session.get_inputs()
    if len(inputs) != 1:
        raise ModelError(path, f"expected one image input, found {len(inputs)}")
    shape = inputs[0].shape
    if len(shape) != 4 or shape[1] not in (3, "3"):
        raise ModelError(path, f"expected an image input of shape (1, 3, H, W), found {shape}")
    if inputs[0].type != "tensor(float)":
        raise ModelError(path, f"expected a float32 image input, found {inputs[0].type}")
    fixed = isinstance(shape[2], int) and isinstance(shape[3], int)
    metadata = {key: _parse(value) for key, value in session.get_modelmeta().custom_metadata_map.items()}
    sidecar = path.with_suffix(".json")
    if sidecar.is_file():
        try:
            metadata.update(json.loads(sidecar.read_text()))
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise ModelError(sidecar, f"sidecar is not valid JSON ({error})") from None
    return LoadedModel(path, session, inputs[0].name, (shape[2], shape[3]) if fixed else None, metadata)


def _parse(value: str):
    try:
        return ast.literal_eval(value)
    except (ValueError, SyntaxError, MemoryError, RecursionError):
        return value


def class_names(model: LoadedModel) -> list[str] | None:
    """Class names by index from metadata `names` (a list, or a dict of index -> name), or None if absent."""
    names = model.metadata.get("names")
    if names is None:
        return None
    if isinstance(names, dict):
        try:
            indexed = {int(k): str(v) for k, v in names.items()}
        except (TypeError, ValueError):
            raise ModelError(
                model.path, f"metadata 'names' keys must be class indices, got {list(names)[:3]}"
            ) from None
        if sorted(indexed) != list(range(len(indexed))):
            raise ModelError(model.path, "metadata 'names' must number the classes 0, 1, 2, ... without gaps")
        return [indexed[i] for i in range(len(indexed))]
    if isinstance(names, (list, tuple)) and all(isinstance(n, str) for n in names):
        return list(names)
    raise ModelError(model.path, f"metadata 'names' must be a list or an index -> name mapping, got {names!r:.80}")


def input_size(model: LoadedModel, requested: int) -> tuple[int, int]:
    """(height, width) to feed: the fixed input, else `requested` (> 0) or metadata `imgsz`.

    A request that contradicts a fixed input is an error, as is a size-free model with neither.
    """
    if model.input_hw is not None:
        if requested and (requested, requested) != model.input_hw:
            raise ModelError(
                model.path,
                f"takes a fixed {model.input_hw[1]}x{model.input_hw[0]} input, "
                f"not {requested}x{requested}; set the input size to 0",
            )
        return model.input_hw
    if requested:
        return requested, requested
    size = model.metadata.get("imgsz")
    if isinstance(size, int) and size > 0:
        return size, size
    if isinstance(size, (list, tuple)) and len(size) == 2 and all(isinstance(v, int) and v > 0 for v in size):
        return int(size[0]), int(size[1])
    raise ModelError(
        model.path, "takes any input size but names none: add metadata 'imgsz' or a sidecar JSON, or give an input size"
    )


def rgb_uint8(image: np.ndarray, detector: str) -> np.ndarray:
    """(H, W, 3) uint8 RGB from a (H, W) or (H, W, 3) uint8/uint16 image; anything else is a ParameterError."""
    require_image(image, owner=f"detector {detector!r}")
    return to_rgb_uint8(image)
