"""The `iiw` command. Every deliberate error becomes one line on stderr and a non-zero exit, never a traceback."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from pathlib import Path

from iiw.pipelines.errors import PipelineError
from iiw.pipelines.geometry.params import DEFAULT_LOCALIZATION
from iiw.server.cli_support import add_frame_policy_arguments, parse_json_object
from iiw.server.errors import DomainError

EXIT_BAD_INPUT = 2


def main(argv: list[str] | None = None) -> int:
    # OpenCV's own warnings about a bad file would add lines to the one clear message the user gets.
    os.environ.setdefault("OPENCV_LOG_LEVEL", "OFF")
    parser = _parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "run"):
        parser.print_help()
        return EXIT_BAD_INPUT
    try:
        return args.run(args) or 0
    except (DomainError, PipelineError) as error:
        print(f"iiw: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as error:
        where = f"{error.filename}: " if error.filename else ""
        print(f"iiw: error: {where}{error.strerror or error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("iiw: interrupted; nothing half-written was kept", file=sys.stderr)
        return 130


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage mistake is one line on stderr (the full usage is one --help away)."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _help_of(parser: argparse.ArgumentParser) -> Callable[[argparse.Namespace], int]:
    def run(_args: argparse.Namespace) -> int:
        parser.print_help()
        return EXIT_BAD_INPUT

    return run


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="iiw",
        description="IIW remote inspection console: ingest recordings, detect and locate cracks, review them.",
    )
    commands = parser.add_subparsers(title="commands", metavar="COMMAND")

    def command(name: str, run: Callable | None, help: str, *, group=commands) -> argparse.ArgumentParser:
        """A sub-command; `run` None makes a group that, given none of its own sub-commands, prints its help."""
        sub = group.add_parser(name, help=help, description=help)
        sub.set_defaults(run=run or _help_of(sub))
        return sub

    from iiw.server import cli_commands as c

    serve = command("serve", c.serve, "Serve the console (web pages, API, 3D scenes) and print its URL.")
    serve.add_argument("--host", help="address to listen on (default IIW_HOST or 127.0.0.1)")
    serve.add_argument("--port", type=int, help="port to listen on (default IIW_PORT or 8000)")

    demo = command("demo", c.demo, "Build the sample flight, ingest it if needed, and serve the console.")
    demo.add_argument("--port", type=int, help="port to listen on (default IIW_PORT or 8000)")
    demo.add_argument("--no-serve", action="store_true", help="prepare the demo flight and stop")

    sample = command(
        "sample-flight", c.sample_flight, "Write a synthetic riveted-panel RGB-D recording with ground truth."
    )
    sample.add_argument("out", type=Path, help="folder to create (must not exist or be empty)")
    sample.add_argument("--trajectory", choices=["line", "zigzag"], default="line", help="camera path (default line)")
    sample.add_argument("--seed", type=int, default=0, help="random seed: the same seed writes the same flight")
    sample.add_argument("--frames", type=int, help="number of frames (default: the trajectory's own)")
    sample.add_argument(
        "--randomise",
        action="store_true",
        help="vary lighting, paint, dirt, glare, seams, scratches, rivets, the panel's edge, motion blur, depth "
        "bias, noise and dropouts and the recorded pose's error, all drawn from --seed",
    )
    sample.add_argument("--frame-rate", type=float, metavar="HZ", help="frame clock, 1-60 Hz (default 10)")
    sample.add_argument("--image-size", choices=["848x480", "640x480"], help="image size (default 848x480)")
    from iiw.server.localization.cli import add_render_arguments

    add_render_arguments(sample)
    from iiw.pipelines.recordings.formats import LAYOUTS

    sample.add_argument(
        "--format",
        choices=list(LAYOUTS),
        default="native",
        help="layout to write (default native; bags and video carry no ground truth)",
    )

    ingest = command(
        "ingest", c.ingest, "Ingest a recording folder: detect, locate and fuse cracks; prints the flight id."
    )
    from iiw.server.recordings.cli import add_recording_arguments

    add_recording_arguments(ingest)
    ingest.add_argument("--allow-duplicate", action="store_true", help="ingest even if this recording already was")
    ingest.add_argument("--name", help="flight name (default: the recording's)")
    ingest.add_argument("--detector", default="baseline", help="registered detector to run (default baseline)")
    ingest.add_argument("--params", type=parse_json_object, default={}, metavar="JSON", help="detector parameters")
    ingest.add_argument("--model", type=Path, metavar="PATH", help="ONNX model for a neural detector (yolo, crackseg)")
    gate_mm = DEFAULT_LOCALIZATION.gate_m * 1000.0
    ingest.add_argument(
        "--gate-mm", type=float, default=gate_mm, help=f"duplicate-rejection distance in mm (default {gate_mm:g})"
    )
    from iiw.server.localization.cli import add_localization_arguments

    add_localization_arguments(ingest)
    add_frame_policy_arguments(ingest)
    ingest.add_argument(
        "--workers", type=int, metavar="N", help="processes that store and process frames (default: one per core)"
    )

    from iiw.server.live.cli import add_stream_command

    add_stream_command(command)

    findings = command("findings", c.findings, "Export a flight's findings as JSON or CSV.")
    findings.add_argument("flight", help="flight id or name")
    findings.add_argument("--format", choices=["json", "csv"], default="json", help="output format (default json)")
    findings.add_argument(
        "--all",
        dest="include_weak",
        action="store_true",
        help="also the weak-evidence findings, below the run's reporting threshold (marked weak_evidence)",
    )

    detect = command("detect", c.detect, "Run a registered detector on still images.")
    detect.add_argument("images", type=Path, nargs="+", metavar="IMAGE", help="image files (PNG, JPEG, ...)")
    detect.add_argument("--detector", default="baseline", help="registered detector (default baseline)")
    detect.add_argument("--params", type=parse_json_object, default={}, metavar="JSON", help="detector parameters")
    detect.add_argument("--format", choices=["json", "text"], default="json", help="output format (default json)")
    detect.add_argument("--masks", type=Path, metavar="DIR", help="write one binary PNG mask per image here")
    detect.add_argument(
        "--sweep",
        action="store_true",
        help="the images are one light sweep of one spot (the iiw detector tells scratches by it)",
    )
    detect.add_argument("--model", type=Path, metavar="PATH", help="ONNX model for a neural detector (yolo, crackseg)")

    from iiw.server.runs.cli import add_commands as add_run_commands

    add_run_commands(command)

    from iiw.server.sweeps.cli import add_commands as add_sweep_commands

    add_sweep_commands(command)

    from iiw.server.auth.cli import add_commands as add_account_commands
    from iiw.server.reports.cli import add_commands as add_report_commands

    add_account_commands(command)
    add_report_commands(command)

    db = command("db", None, "Database migrations.")
    db_commands = db.add_subparsers(title="db commands", metavar="DB_COMMAND")
    upgrade = command("upgrade", c.db_upgrade, "Upgrade the database to the latest schema.", group=db_commands)
    upgrade.add_argument("--revision", default="head", help="target revision (default head)")
    command("current", c.db_current, "Print the database's schema revision and the latest one.", group=db_commands)
    return parser


if __name__ == "__main__":
    sys.exit(main())
