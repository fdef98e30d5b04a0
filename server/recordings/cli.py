"""The options that say which recording to read and how (format, intrinsics, bag topics, rig, stereo
calibration), shared by `iiw ingest` and `iiw stream`, and what reading it reports."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from iiw.pipelines.recordings.formats import AUTO, FORMAT_CHOICES, describe_formats
from iiw.pipelines.recordings.types import RecordingOptions
from iiw.server.cli_support import parse_intrinsics, parse_json_matrix


def parse_rigid_transform(text: str) -> np.ndarray:
    """A 4x4 row-major JSON list, e.g. '[[1,0,0,0.1],[0,1,0,0],[0,0,1,0],[0,0,0,1]]'."""
    matrix = parse_json_matrix(text)
    rotation = matrix[:3, :3]
    if not (
        np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-3)
        and np.linalg.det(rotation) > 0
        and np.allclose(matrix[3], [0, 0, 0, 1])
    ):
        raise argparse.ArgumentTypeError("the camera-to-body transform must be a rotation and a translation")
    return matrix


def add_recording_arguments(parser: argparse.ArgumentParser) -> None:
    """The recording's path and the options that describe it (shared by `iiw ingest` and `iiw stream`)."""
    parser.add_argument("path", type=Path, help=f"the recording: {describe_formats()}")
    parser.add_argument(
        "--format", choices=FORMAT_CHOICES, default=AUTO, help=f"its format (default {AUTO}: told from the path)"
    )
    parser.add_argument(
        "--intrinsics", type=parse_intrinsics, metavar="FX,FY,CX,CY", help="camera intrinsics in pixels"
    )
    group = parser.add_argument_group("file recordings (ROS bags, RealSense, stereo, video)")
    group.add_argument("--colour-topic", help="ROS colour image topic (default: the only one, or the ACIS one)")
    group.add_argument("--depth-topic", help="ROS depth image topic, registered to colour (aligned_depth_to_color)")
    group.add_argument("--right-topic", help="ROS right image topic of a stereo pair")
    group.add_argument("--camera-info-topic", help="ROS camera_info topic (default: the colour topic's sibling)")
    group.add_argument("--pose-topic", help="ROS pose topic: PoseStamped, Odometry or /tf (default: mavros')")
    group.add_argument("--body-frame", help="tf frame of the vehicle body (default: the pose's child frame, base_link)")
    group.add_argument(
        "--camera-to-body",
        type=parse_rigid_transform,
        metavar="JSON",
        help="4x4 camera-to-body rig overriding tf (without either, the pose is the camera's)",
    )
    group.add_argument("--calibration", help="stereo calibration file (OpenCV YAML/JSON or KITTI calib.txt)")
    group.add_argument(
        "--depth-scale",
        type=float,
        metavar="UNITS_PER_M",
        help="raw 16-bit depth units per metre where the recording does not say (default 1000)",
    )


def options_from(args: argparse.Namespace) -> RecordingOptions:
    return RecordingOptions(
        colour_topic=args.colour_topic,
        depth_topic=args.depth_topic,
        right_topic=args.right_topic,
        camera_info_topic=args.camera_info_topic,
        pose_topic=args.pose_topic,
        body_frame=args.body_frame,
        camera_to_body=args.camera_to_body,
        calibration=args.calibration,
        depth_scale=args.depth_scale,
    )


def report_recording(recording, path) -> None:
    """On stderr: which topics a bag is read from, and one line per warning the reader raised (skipped frames
    are counted there)."""
    chosen = [f"{role} {topic}" for role, topic in getattr(recording, "topics", {}).items() if topic]
    if chosen:
        print(f"{path}: reading {', '.join(chosen)}", file=sys.stderr)
    for warning in getattr(recording, "warnings", ()):
        print(f"{path}: warning: {warning}", file=sys.stderr)
