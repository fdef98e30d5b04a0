"""What every `iiw` command shares: argument parsers for numbers and JSON, the progress bar, the database.

Each feature's cli.py registers its commands with server.cli and takes these from here, so no command reaches
into another feature's module for a helper.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from sqlalchemy.orm import Session, sessionmaker

from iiw.server.config import Settings, get_settings
from iiw.server.models import ProcessingRun


def parse_intrinsics(text: str) -> tuple[float, float, float, float]:
    """'fx,fy,cx,cy' in pixels as four floats."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4:
        raise argparse.ArgumentTypeError(f"expected four numbers fx,fy,cx,cy, got {text!r}")
    return values


def parse_json_object(text: str) -> dict[str, Any]:
    """A JSON object such as '{"threshold": 0.5}'."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise argparse.ArgumentTypeError(f"not valid JSON ({error.msg} at character {error.pos}): {text!r}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object such as '{{\"threshold\": 0.5}}', got {text!r}")
    return value


def parse_json_matrix(text: str) -> np.ndarray:
    """(4, 4) float64 from a row-major JSON list of finite numbers, e.g. '[[1,0,0,0.1],[0,1,0,0],...]'."""
    try:
        matrix = np.array(json.loads(text), dtype=np.float64)
    except (json.JSONDecodeError, ValueError, TypeError):
        matrix = np.zeros(0)
    if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
        raise argparse.ArgumentTypeError(f"expected a 4x4 JSON list of numbers, got {text!r}")
    return matrix


def add_frame_policy_arguments(parser: argparse.ArgumentParser) -> None:
    """`--frame-policy MODE` and `--frame-policy-params JSON`, the same for `iiw ingest` and `iiw stream`."""
    from typing import get_args

    from iiw.pipelines.frame_policy import FramePolicyMode, FramePolicyParams

    default = FramePolicyParams().mode
    parser.add_argument(
        "--frame-policy",
        choices=get_args(FramePolicyMode),
        default=default,
        help=f"which frames are processed (default {default}; every frame is stored either way)",
    )
    parser.add_argument(
        "--frame-policy-params",
        type=parse_json_object,
        default={},
        metavar="JSON",
        help="the frame policy's other parameters (GET /api/pipelines lists them), e.g. '{\"views_per_candidate\": 8}'",
    )


def frame_policy_from(args: argparse.Namespace) -> dict[str, Any]:
    """The raw FramePolicyParams given by add_frame_policy_arguments' flags (validated by the pipeline)."""
    return {**args.frame_policy_params, "mode": args.frame_policy}


def progress_bar(description: str) -> Progress:
    """A progress bar on stderr, so that stdout carries only the result (a path, a flight id).

    It is transient, so a failure leaves just its one error line; off a terminal it draws nothing.
    """
    console = Console(stderr=True)
    return Progress(
        TextColumn(description),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=True,
        redirect_stdout=False,
        disable=not console.is_terminal,
    )


def open_database(settings: Settings | None = None) -> sessionmaker[Session]:
    """A session factory on the settings' database (IIW_* settings by default), migrated to the latest schema."""
    from iiw.server.db import prepare_database, session_factory

    return session_factory(prepare_database(settings or get_settings()))


def run_summary(run: ProcessingRun) -> str:
    """'N detections, K findings (W more of weak evidence)': what a run found, as the ingest and process commands
    print it; the weak ones are below the run's reporting threshold and listed only with --all."""
    from iiw.server.findings.service import weak_evidence

    weak = sum(weak_evidence(finding) for finding in run.findings)
    return f"{len(run.detections)} detections, {len(run.findings) - weak} findings ({weak} more of weak evidence)"
