"""IIW's native flight format: manifest.json, colour/ and depth/ images, poses.txt (docs/flight-format.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from iiw.pipelines.errors import ParameterError, RecordingError
from iiw.pipelines.frames import CameraModel, StereoCalibration
from iiw.pipelines.geometry.rigs import RIG_PRESETS, compose_chain
from iiw.pipelines.recordings.metadata import is_number, read_ground_truth, read_json_object
from iiw.pipelines.recordings.paths import listed_path
from iiw.pipelines.recordings.tum import POSE_TOLERANCE_S, read_distortion, read_pose_file
from iiw.pipelines.recordings.types import FrameSource, Intrinsics, Recording

MANIFEST_FORMAT = "iiw-flight"
MANIFEST_VERSION = 1
_RIGHT_KEYS = ("fx", "fy", "cx", "cy", "baseline_m")


def _require_keys(path: Path, data: dict, keys: tuple[str, ...], where: str) -> None:
    missing = [key for key in keys if key not in data]
    if missing:
        raise RecordingError(path, f"{where} is missing {', '.join(repr(k) for k in missing)}")


def _positive(path: Path, value: object, where: str, *, whole: bool = False) -> float:
    if not is_number(value) or value <= 0 or (whole and value != int(value)):
        kind = "a positive whole number" if whole else "a positive number"
        raise RecordingError(path, f"{where} must be {kind}, not {value!r}")
    return value


def _rigid_transform(path: Path, value: object, where: str) -> np.ndarray:
    """(4, 4) float64 from a row-major nested list; it must be a rotation and translation."""
    if not (
        isinstance(value, list)
        and len(value) == 4
        and all(isinstance(r, list) and len(r) == 4 and all(is_number(v) for v in r) for r in value)
    ):
        raise RecordingError(path, f"{where} must be a 4x4 list of numbers")
    matrix = np.array(value, dtype=np.float64)
    rotation = matrix[:3, :3]
    # Rounded hand-written rigs (0.7071...) should pass; anything scaling or shearing should not.
    orthonormal = np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-3) and np.linalg.det(rotation) > 0
    if not orthonormal or not np.allclose(matrix[3], [0, 0, 0, 1]):
        raise RecordingError(path, f"{where} must be a rigid transform (a rotation, a translation, last row 0 0 0 1)")
    return matrix


def _camera_to_body(path: Path, value: object) -> np.ndarray:
    """A 4x4 transform, a rig preset name ('acis', 'identity'), or a chain of them listed from the camera out."""
    if isinstance(value, str):
        if value not in RIG_PRESETS:
            known = ", ".join(RIG_PRESETS)
            raise RecordingError(path, f"camera 'camera_to_body' {value!r} is not a known rig ({known})")
        return RIG_PRESETS[value].copy()
    # One matrix is a list of four rows of numbers; a chain is a list of matrices and preset names.
    is_matrix = isinstance(value, list) and all(isinstance(r, list) and all(is_number(v) for v in r) for r in value)
    if isinstance(value, list) and value and not is_matrix:
        links = [v if isinstance(v, str) else _rigid_transform(path, v, "camera 'camera_to_body' link") for v in value]
        try:
            return compose_chain(links)
        except ParameterError as error:
            raise RecordingError(path, f"camera 'camera_to_body': {error}") from None
    return _rigid_transform(path, value, "camera 'camera_to_body'")


def _stereo(path: Path, right: dict) -> StereoCalibration:
    baseline = right["baseline_m"]
    if baseline <= 0:
        raise RecordingError(path, f"camera 'right' 'baseline_m' must be positive, not {baseline!r}")
    extrinsics = right.get("right_from_left")
    return StereoCalibration(
        fx=float(right["fx"]),
        fy=float(right["fy"]),
        cx=float(right["cx"]),
        cy=float(right["cy"]),
        baseline_m=float(baseline),
        distortion=read_distortion(path, right.get("distortion"), "camera 'right' 'distortion'"),
        right_from_left=None
        if extrinsics is None
        else _rigid_transform(path, extrinsics, "camera 'right' 'right_from_left'"),
    )


def _camera(path: Path, camera: object, intrinsics: Intrinsics | None) -> CameraModel:
    if not isinstance(camera, dict):
        raise RecordingError(path, "'camera' must be an object")
    keys = ("fx", "fy", "cx", "cy", "width", "height", "depth_scale", "camera_to_body")
    _require_keys(path, camera, keys, "'camera'")
    for key in ("fx", "fy", "depth_scale"):
        _positive(path, camera[key], f"camera {key!r}")
    for key in ("width", "height"):
        _positive(path, camera[key], f"camera {key!r}", whole=True)
    for key in ("cx", "cy"):
        if not is_number(camera[key]):
            raise RecordingError(path, f"camera {key!r} must be a number, not {camera[key]!r}")
    right = camera.get("right")
    if right is not None:
        if not isinstance(right, dict):
            raise RecordingError(path, "camera 'right' must be null or an object with fx, fy, cx, cy, baseline_m")
        _require_keys(path, right, _RIGHT_KEYS, "camera 'right'")
        for key in _RIGHT_KEYS:
            if not is_number(right[key]):
                raise RecordingError(path, f"camera 'right' {key!r} must be a number, not {right[key]!r}")
    fx, fy, cx, cy = intrinsics or (camera["fx"], camera["fy"], camera["cx"], camera["cy"])
    return CameraModel(
        fx=float(fx),
        fy=float(fy),
        cx=float(cx),
        cy=float(cy),
        width=int(camera["width"]),
        height=int(camera["height"]),
        depth_scale=float(camera["depth_scale"]),
        camera_to_body=_camera_to_body(path, camera["camera_to_body"]),
        distortion=read_distortion(path, camera.get("distortion"), "camera 'distortion'"),
        right=None if right is None else _stereo(path, right),
    )


def _listed_file(folder: Path, manifest: Path, frame: dict, key: str, number: int) -> Path:
    path = listed_path(folder, frame[key], listed_in=manifest, what=f"frame {number} {key!r}")
    if not path.is_file():
        raise RecordingError(path, f"is listed as frame {number} {key!r} in {manifest.name} but does not exist")
    return path


def read_native(folder: Path, *, intrinsics: Intrinsics | None = None, pose_time_offset_s: float = 0.0) -> Recording:
    """Validate a native flight folder and index its frames; `intrinsics` overrides the manifest's fx, fy, cx, cy.

    Each frame's pose is interpolated to its timestamp plus pose_time_offset_s (the pose clock's lead)."""
    manifest_path = folder / "manifest.json"
    if not manifest_path.is_file():
        raise RecordingError(manifest_path, "is missing; a native flight needs one")
    manifest = read_json_object(manifest_path)
    _require_keys(manifest_path, manifest, ("format", "version", "name", "structure", "camera", "frames"), "manifest")
    if manifest["format"] != MANIFEST_FORMAT:
        raise RecordingError(manifest_path, f"'format' must be {MANIFEST_FORMAT!r}, not {manifest['format']!r}")
    if manifest["version"] != MANIFEST_VERSION or isinstance(manifest["version"], bool):
        raise RecordingError(manifest_path, f"'version' {manifest['version']!r} is not supported (expected 1)")
    if not isinstance(manifest["name"], str) or not manifest["name"]:
        raise RecordingError(manifest_path, f"'name' must be a non-empty string, not {manifest['name']!r}")
    structure = manifest["structure"]
    if not isinstance(structure, dict):
        raise RecordingError(manifest_path, "'structure' must be an object with kind and identifier")
    _require_keys(manifest_path, structure, ("kind", "identifier"), "'structure'")
    for key in ("kind", "identifier"):
        if not isinstance(structure[key], str) or not structure[key]:
            raise RecordingError(manifest_path, f"structure {key!r} must be a non-empty string")
    camera = _camera(manifest_path, manifest["camera"], intrinsics)
    stereo = manifest["camera"].get("right") is not None

    frames = manifest["frames"]
    if not isinstance(frames, list) or not frames:
        raise RecordingError(manifest_path, "'frames' must be a non-empty list")
    track = read_pose_file(folder / "poses.txt")
    sources = []
    for number, frame in enumerate(frames):
        if not isinstance(frame, dict):
            raise RecordingError(manifest_path, f"frame {number} must be an object")
        _require_keys(manifest_path, frame, ("timestamp", "colour", *(["right"] if stereo else [])), f"frame {number}")
        timestamp = frame["timestamp"]
        if not is_number(timestamp):
            raise RecordingError(manifest_path, f"frame {number} 'timestamp' must be a number, not {timestamp!r}")
        colour = _listed_file(folder, manifest_path, frame, "colour", number)
        depth = _listed_file(folder, manifest_path, frame, "depth", number) if frame.get("depth") is not None else None
        right = _listed_file(folder, manifest_path, frame, "right", number) if stereo else None
        pose = track.at(float(timestamp) + pose_time_offset_s, tolerance_s=POSE_TOLERANCE_S)
        if pose is None:
            raise RecordingError(
                track.path, f"has no pose within {POSE_TOLERANCE_S} s of frame {number} (t = {timestamp})"
            )
        sources.append(
            FrameSource(timestamp=float(timestamp), colour=colour, depth=depth, body_to_world=pose, right=right)
        )

    return Recording(
        path=folder,
        format="native",
        name=manifest["name"],
        structure={"kind": structure["kind"], "identifier": structure["identifier"]},
        camera=camera,
        skipped=0,
        ground_truth=read_ground_truth(folder),
        sources=tuple(sources),
    )
