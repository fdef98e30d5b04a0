"""The ingest flags of localization: which locator, its parameters, the pose clock's offset, a structure model."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import get_args

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.geometry.params import LocalizationParams
from iiw.pipelines.recordings.structure_model import StructureModel, load_structure_model
from iiw.pipelines.sample.options import DEFAULT_STANDOFF_M, RenderOptions
from iiw.server.cli_support import parse_json_matrix, parse_json_object
from iiw.server.errors import BadInput

_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}


def add_localization_arguments(parser: argparse.ArgumentParser) -> None:
    locator = LocalizationParams.model_fields["locator"]
    parser.add_argument(
        "--locator",
        choices=get_args(locator.annotation),
        default=locator.default,
        help=f"{locator.description} (default {locator.default})",
    )
    parser.add_argument(
        "--localization",
        type=parse_json_object,
        default={},
        metavar="JSON",
        help="localization parameters, e.g. '{\"shape_gate_m\": 0.02}' (see /api/pipelines)",
    )
    parser.add_argument(
        "--stereo",
        type=parse_json_object,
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
        type=parse_json_matrix,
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
