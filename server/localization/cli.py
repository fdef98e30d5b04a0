"""The ingest flags of localization: which locator, its parameters, the pose clock's offset, a structure model."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.recordings.structure_model import StructureModel, load_structure_model
from iiw.pipelines.sample.options import DEFAULT_STANDOFF_M, RenderOptions
from iiw.server.errors import BadInput

_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}


def add_localization_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--locator",
        choices=["iiw", "acis"],
        default="iiw",
        help="iiw: crack line, surface plane, covariance, multi-view fusion (default); "
        "acis: box centre and duplicate rejection as published",
    )
    parser.add_argument(
        "--localization",
        type=_json_object,
        default={},
        metavar="JSON",
        help="localization parameters, e.g. '{\"shape_gate_m\": 0.02}' (see /api/pipelines)",
    )
    parser.add_argument(
        "--stereo",
        type=_json_object,
        default={},
        metavar="JSON",
        help='stereo matching parameters for recordings without depth, e.g. \'{"matcher": "sgbm"}\'',
    )
    parser.add_argument(
        "--pose-time-offset",
        type=float,
        default=0.0,
        metavar="SECONDS",
        help="the pose clock runs this far ahead of the image clock (native and TUM folders)",
    )
    parser.add_argument(
        "--structure-model",
        type=Path,
        metavar="FILE",
        help="OBJ, STL, PLY or glTF model of the structure, shown in the 3D scene",
    )
    parser.add_argument(
        "--structure-model-units", choices=sorted(_UNITS), default="m", help="units the model is drawn in (default m)"
    )
    parser.add_argument(
        "--structure-model-pose",
        type=_json_matrix,
        metavar="JSON",
        help="4x4 row-major transform placing the model in the flight's world (default identity)",
    )


def add_render_arguments(parser: argparse.ArgumentParser) -> None:
    """sample-flight's rendering options (pipelines.sample.options)."""
    parser.add_argument(
        "--standoff",
        type=float,
        default=DEFAULT_STANDOFF_M,
        metavar="METRES",
        help="camera distance from the panel, 0.3-3 m (default 1)",
    )
    parser.add_argument(
        "--depth-noise", type=float, metavar="K", help="depth noise sigma = K z^2 (default 0.005, a RealSense D455's)"
    )
    parser.add_argument(
        "--stereo-baseline",
        type=float,
        metavar="METRES",
        help="also render a right camera this far to the right (native format: right/ images)",
    )
    parser.add_argument("--no-depth", action="store_true", help="leave depth out: a stereo-only recording")


def render_options_from(args: argparse.Namespace) -> RenderOptions | None:
    """The sample-flight rendering options, None for the defaults; BadInput names a wrong value."""
    given = {"standoff_m": args.standoff, "stereo_baseline_m": args.stereo_baseline, "depth": not args.no_depth}
    if args.depth_noise is not None:
        given["depth_noise_per_m2"] = args.depth_noise
    try:
        options = RenderOptions(**given)
    except ParameterError as error:
        raise BadInput(str(error)) from None
    return None if options == RenderOptions() else options


def structure_model_from(args: argparse.Namespace) -> StructureModel | None:
    """The --structure-model, loaded and registered to the world, or None."""
    if args.structure_model is None:
        return None
    return load_structure_model(
        args.structure_model,
        model_to_world=args.structure_model_pose,
        metres_per_unit=_UNITS[args.structure_model_units],
    )


def _json_object(text: str) -> dict:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise argparse.ArgumentTypeError(f"not valid JSON ({error.msg})") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError("must be a JSON object")
    return value


def _json_matrix(text: str) -> np.ndarray:
    try:
        matrix = np.array(json.loads(text), dtype=np.float64)
    except (json.JSONDecodeError, ValueError, TypeError):
        raise argparse.ArgumentTypeError("must be a JSON 4x4 list of numbers") from None
    if matrix.shape != (4, 4):
        raise argparse.ArgumentTypeError(f"must be 4x4, not {matrix.shape}")
    return matrix
