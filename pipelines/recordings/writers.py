"""Writing recordings to folders, in IIW's native flight format and in the TUM RGB-D layout (docs/flight-format.md).

Each writer fills a hidden sibling folder and renames it into place only once everything is written, so a
failed or interrupted write never leaves a half-written recording under the requested name.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from iiw.pipelines.errors import RecordingError
from iiw.pipelines.frames import CameraModel, Frame
from iiw.pipelines.geometry.poses import matrix_to_quaternion
from iiw.pipelines.recordings.native import MANIFEST_FORMAT, MANIFEST_VERSION
from iiw.pipelines.recordings.staging import staged
from iiw.pipelines.recordings.tum import TUM_DEPTH_SCALE

TUM_TIME_ORIGIN_S = 1_700_000_000.0
_MAX_DEPTH_RAW = np.iinfo(np.uint16).max

Progress = Callable[[int], None]


def write_native(
    out_dir: Path,
    *,
    name: str,
    structure: dict,
    camera: CameraModel,
    frames: Iterable[Frame],
    ground_truth: dict | None,
    progress: Progress | None = None,
) -> Path:
    """Write a native flight (manifest.json, colour/, depth/, poses.txt, ground_truth.json) into `out_dir`.

    Depth is stored as 16-bit raw = metres * camera.depth_scale; poses.txt holds the body-to-world poses.
    progress, if given, is called after each frame with the number of frames written so far.
    Returns out_dir. RecordingError if out_dir is a non-empty folder or a frame does not fit the camera.
    """
    out_dir = Path(out_dir)
    if not isinstance(name, str) or not name:
        raise RecordingError(out_dir, f"flight name must be a non-empty string, not {name!r}")
    if not (
        isinstance(structure, dict)
        and all(isinstance(structure.get(k), str) and structure[k] for k in ("kind", "identifier"))
    ):
        raise RecordingError(out_dir, f"structure must have non-empty 'kind' and 'identifier', not {structure!r}")
    with staged(out_dir, folder=True) as staging:
        (staging / "colour").mkdir()
        (staging / "depth").mkdir()
        listed, pose_lines = [], []
        for count, frame in enumerate(frames, start=1):
            stem = f"{count - 1:06d}.png"
            colour_name = f"colour/{stem}"
            entry: dict[str, float | str] = {"timestamp": round(float(frame.timestamp), 6), "colour": colour_name}
            _write_colour(staging / colour_name, frame, camera)
            if frame.depth is not None:
                depth_name = f"depth/{stem}"
                entry["depth"] = depth_name
                _write_depth(staging / depth_name, frame, camera, depth_scale=camera.depth_scale)
            if camera.right is not None:
                if frame.right is None:
                    raise RecordingError(out_dir, f"frame {frame.index} has no right image, but the camera is stereo")
                (staging / "right").mkdir(exist_ok=True)
                right_name = f"right/{stem}"
                entry["right"] = right_name
                _write_colour(staging / right_name, replace(frame, colour=frame.right), camera)
            listed.append(entry)
            pose_lines.append(pose_line(frame.timestamp, _checked_pose(frame, out_dir)))
            if progress is not None:
                progress(count)
        if not listed:
            raise RecordingError(out_dir, "no frames to write; a flight needs at least one")
        (staging / "poses.txt").write_text("".join(pose_lines), encoding="utf-8")
        manifest = {
            "format": MANIFEST_FORMAT,
            "version": MANIFEST_VERSION,
            "name": name,
            "structure": {"kind": structure["kind"], "identifier": structure["identifier"]},
            "camera": {
                **_intrinsics(camera),
                "depth_scale": float(camera.depth_scale),
                "camera_to_body": np.asarray(camera.camera_to_body, dtype=float).tolist(),
                **({"distortion": list(camera.distortion)} if camera.distortion else {}),
                "right": _stereo(camera),
            },
            "frames": listed,
        }
        _write_json(staging / "manifest.json", manifest)
        if ground_truth is not None:
            _write_json(staging / "ground_truth.json", ground_truth)
    return out_dir


def write_tum(
    out_dir: Path,
    *,
    camera: CameraModel,
    frames: Iterable[Frame],
    ground_truth: dict | None,
    progress: Progress | None = None,
) -> Path:
    """Write a TUM RGB-D recording (rgb/, depth/, rgb.txt, depth.txt, groundtruth.txt, intrinsics.json).

    Files are named by timestamp, TUM_TIME_ORIGIN_S + frame.timestamp, to the microsecond. Depth is 16-bit
    raw = metres * 5000. groundtruth.txt holds the camera-to-world poses (body_to_world @ camera_to_body).
    progress, if given, is called after each frame with the number of frames written so far.
    Returns out_dir. RecordingError if out_dir is a non-empty folder or a frame does not fit the camera.
    """
    out_dir = Path(out_dir)
    with staged(out_dir, folder=True) as staging:
        (staging / "rgb").mkdir()
        (staging / "depth").mkdir()
        rgb_lines, depth_lines, pose_lines = [], [], []
        for count, frame in enumerate(frames, start=1):
            seconds = TUM_TIME_ORIGIN_S + float(frame.timestamp)
            stamp = f"{seconds:.6f}"
            colour_name = f"rgb/{stamp}.png"
            if (staging / colour_name).exists():
                raise RecordingError(
                    out_dir, f"frame {frame.index} has the same timestamp as an earlier frame ({stamp})"
                )
            _write_colour(staging / colour_name, frame, camera)
            rgb_lines.append(f"{stamp} {colour_name}\n")
            if frame.depth is not None:
                depth_name = f"depth/{stamp}.png"
                _write_depth(staging / depth_name, frame, camera, depth_scale=TUM_DEPTH_SCALE)
                depth_lines.append(f"{stamp} {depth_name}\n")
            _checked_pose(frame, out_dir)
            pose_lines.append(pose_line(seconds, frame.camera_to_world(camera)))
            if progress is not None:
                progress(count)
        if not rgb_lines:
            raise RecordingError(out_dir, "no frames to write; a recording needs at least one")
        name = out_dir.name
        _write_index(staging / "rgb.txt", ["color images", f"file: '{name}'", "timestamp filename"], rgb_lines)
        _write_index(staging / "depth.txt", ["depth maps", f"file: '{name}'", "timestamp filename"], depth_lines)
        _write_index(
            staging / "groundtruth.txt",
            ["ground truth trajectory", f"file: '{name}'", "timestamp tx ty tz qx qy qz qw"],
            pose_lines,
        )
        _write_json(staging / "intrinsics.json", {**_intrinsics(camera), "depth_scale": TUM_DEPTH_SCALE})
        if ground_truth is not None:
            _write_json(staging / "ground_truth.json", ground_truth)
    return out_dir


def _write_colour(path: Path, frame: Frame, camera: CameraModel) -> None:
    colour = frame.colour
    expected = (camera.height, camera.width, 3)
    if not isinstance(colour, np.ndarray) or colour.dtype != np.uint8 or colour.shape != expected:
        found = f"{colour.dtype} {colour.shape}" if isinstance(colour, np.ndarray) else type(colour).__name__
        raise RecordingError(path, f"frame {frame.index} colour must be uint8 of shape {expected}, not {found}")
    _write_png(path, cv2.cvtColor(colour, cv2.COLOR_RGB2BGR))


def _write_depth(path: Path, frame: Frame, camera: CameraModel, *, depth_scale: float) -> None:
    depth = np.asarray(frame.depth)
    if depth.shape != (camera.height, camera.width):
        raise RecordingError(
            path, f"frame {frame.index} depth has shape {depth.shape}, not {(camera.height, camera.width)}"
        )
    metres = depth.astype(np.float64)
    if not np.all(np.isfinite(metres)) or np.any(metres < 0):
        raise RecordingError(path, f"frame {frame.index} depth has negative or non-finite values; holes must be 0")
    raw = np.rint(metres * depth_scale)
    if raw.max(initial=0) > _MAX_DEPTH_RAW:
        raise RecordingError(
            path,
            f"frame {frame.index} depth reaches {metres.max():.2f} m, beyond the {_MAX_DEPTH_RAW / depth_scale:.2f} m "
            f"a 16-bit PNG holds at depth_scale {depth_scale:g}",
        )
    _write_png(path, raw.astype(np.uint16))


def _write_png(path: Path, image: np.ndarray) -> None:
    ok, encoded = cv2.imencode(".png", image)
    if not ok:
        raise RecordingError(path, "could not be encoded as PNG")
    path.write_bytes(encoded.tobytes())


def _checked_pose(frame: Frame, out_dir: Path) -> np.ndarray:
    pose = np.asarray(frame.body_to_world, dtype=np.float64)
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise RecordingError(out_dir, f"frame {frame.index} body_to_world must be a finite 4x4 matrix")
    return pose


def pose_line(timestamp: float, pose: np.ndarray) -> str:
    """TUM pose line 'timestamp tx ty tz qx qy qz qw' for a (4, 4) pose."""
    values = [*pose[:3, 3], *matrix_to_quaternion(pose[:3, :3])]
    return f"{timestamp:.6f} " + " ".join(f"{v:.9f}" for v in values) + "\n"


def _stereo(camera: CameraModel) -> dict | None:
    """The manifest's "right" entry (docs/flight-format.md), None for a single camera."""
    right = camera.right
    if right is None:
        return None
    entry: dict[str, float | list[float]] = {
        "fx": float(right.fx),
        "fy": float(right.fy),
        "cx": float(right.cx),
        "cy": float(right.cy),
        "baseline_m": float(right.baseline_m),
    }
    if right.distortion:
        entry["distortion"] = list(right.distortion)
    if right.right_from_left is not None:
        entry["right_from_left"] = np.asarray(right.right_from_left, dtype=float).tolist()
    return entry


def _intrinsics(camera: CameraModel) -> dict:
    return {
        "fx": float(camera.fx),
        "fy": float(camera.fy),
        "cx": float(camera.cx),
        "cy": float(camera.cy),
        "width": int(camera.width),
        "height": int(camera.height),
    }


def _write_index(path: Path, header: list[str], lines: list[str]) -> None:
    path.write_text("".join(f"# {h}\n" for h in header) + "".join(lines), encoding="utf-8")


def _write_json(path: Path, data: dict) -> None:
    try:
        text = json.dumps(data, indent=2, allow_nan=False)
    except (TypeError, ValueError) as error:
        raise RecordingError(path, f"cannot be stored as JSON ({error})") from None
    path.write_text(text + "\n", encoding="utf-8")
