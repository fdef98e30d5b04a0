"""Stereo recordings: left/ and right/ image folders, or a side-by-side video, with a calibration file.

Frames carry the left image as colour, the right image, no depth, and the camera's right calibration; the
processing step (pipelines.processing) then takes depth from the pair with pipelines.geometry.stereo.

Calibration files (docs/flight-format.md, "Stereo"):
  calib.txt            KITTI: 'P0: ...' and 'P1: ...' (or P2 / P3) 3x4 projection matrices of the rectified pair;
                       baseline = (P_left[0,3] - P_right[0,3]) / fx.
  calibration.yaml     OpenCV FileStorage (YAML, or a .json it reads): K1 (or M1), D1, K2 (or M2), D2, and R, T of
  calibration.json     the right camera (X_right = R X_left + T, T in metres), as cv2.stereoCalibrate gives them.
                       A plain JSON {fx, fy, cx, cy, baseline_m} describes an ideal rectified pair.
Optional beside them: times.txt (one timestamp per frame, seconds; default 10 Hz), poses.txt (TUM lines
`timestamp tx ty tz qx qy qz qw`, body-to-world; without it every frame is at the origin) and camera_to_body.json
(the 4x4 rig; default the identity, so the poses are the left camera's).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from iiw.pipelines.errors import RecordingError
from iiw.pipelines.frames import CameraModel, Frame, StereoCalibration
from iiw.pipelines.recordings.images import image_size, load_colour
from iiw.pipelines.recordings.metadata import is_number
from iiw.pipelines.recordings.paths import within
from iiw.pipelines.recordings.streamed import clock_warnings
from iiw.pipelines.recordings.types import Intrinsics, RecordingOptions, StreamedRecording

CALIBRATION_NAMES = ("calib.txt", "calibration.yaml", "calibration.yml", "calibration.json")
DEFAULT_RATE_HZ = 10.0
POSE_TOLERANCE_S = 0.05
_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".pgm", ".ppm", ".bmp", ".tif", ".tiff")


def is_stereo_folder(path: Path) -> bool:
    """True for a folder with left/ and right/ image folders and a calibration file."""
    folders = (path / "left").is_dir() and (path / "right").is_dir()
    return folders and any((path / n).is_file() for n in CALIBRATION_NAMES)


def read_calibration(path: Path, *, width: int, height: int) -> CameraModel:
    """The left camera with its right camera from a calibration file (KITTI calib.txt, OpenCV YAML or JSON)."""
    if not path.is_file():
        raise RecordingError(path, "does not exist; a stereo recording needs its calibration file")
    if path.name.endswith(".txt"):
        return _kitti(path, width=width, height=height)
    if path.suffix == ".json":
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise RecordingError(path, f"is not readable JSON ({error})") from None
        if isinstance(data, dict) and "baseline_m" in data:
            return _ideal(path, data, width=width, height=height)
        return _opencv(path, lambda key: data.get(key) if isinstance(data, dict) else None, width=width, height=height)
    # OpenCV raises cv2.error (or SystemError wrapping it) for any malformed YAML; both mean a bad file.
    try:
        storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        opened = storage.isOpened()
    except (cv2.error, SystemError):
        opened = False
    if not opened:
        raise RecordingError(path, "is not an OpenCV YAML calibration file")
    try:

        def node(key):
            found = storage.getNode(key)
            return None if found.empty() else found.mat()

        return _opencv(path, node, width=width, height=height)
    except (cv2.error, SystemError):
        raise RecordingError(path, "is not an OpenCV YAML calibration file with K1, D1, K2, D2, R and T") from None
    finally:
        storage.release()


def _matrix(path: Path, value, shape: tuple[int, ...], key: str) -> np.ndarray:
    try:
        matrix = np.asarray(value, dtype=np.float64).reshape(shape)
    except (TypeError, ValueError):
        raise RecordingError(path, f"{key} must be {'x'.join(map(str, shape))} numbers") from None
    if not np.all(np.isfinite(matrix)):
        raise RecordingError(path, f"{key} has non-finite values")
    return matrix


def _camera(path: Path, k: np.ndarray, distortion, right: StereoCalibration, *, width: int, height: int) -> CameraModel:
    if k[0, 0] <= 0 or k[1, 1] <= 0 or right.fx <= 0 or right.fy <= 0:
        raise RecordingError(path, "focal lengths must be positive")
    if not right.baseline_m > 0:
        raise RecordingError(path, f"gives a stereo baseline of {right.baseline_m} m; it must be positive")
    return CameraModel(
        fx=float(k[0, 0]),
        fy=float(k[1, 1]),
        cx=float(k[0, 2]),
        cy=float(k[1, 2]),
        width=width,
        height=height,
        distortion=tuple(float(v) for v in distortion),
        right=right,
    )


def _kitti(path: Path, *, width: int, height: int) -> CameraModel:
    rows: dict[str, np.ndarray] = {}
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as error:
        raise RecordingError(path, f"cannot be read as text ({error})") from None
    for number, line in enumerate(lines, start=1):
        key, _, values = line.partition(":")
        if key.strip() in ("P0", "P1", "P2", "P3"):
            try:
                rows[key.strip()] = _matrix(path, [float(v) for v in values.split()], (3, 4), key.strip())
            except ValueError:
                raise RecordingError(path, f"line {number}: {key.strip()} must be 12 numbers") from None
    left, right = ("P0", "P1") if "P0" in rows and "P1" in rows else ("P2", "P3")
    if left not in rows or right not in rows:
        raise RecordingError(path, "needs the projection matrices P0 and P1 (or P2 and P3) of the rectified pair")
    p_left, p_right = rows[left], rows[right]
    fx = p_left[0, 0]
    baseline = (p_left[0, 3] - p_right[0, 3]) / fx if fx else 0.0
    k = p_left[:, :3]
    return _camera(
        path,
        k,
        (),
        StereoCalibration(
            fx=float(p_right[0, 0]),
            fy=float(p_right[1, 1]),
            cx=float(p_right[0, 2]),
            cy=float(p_right[1, 2]),
            baseline_m=float(baseline),
        ),
        width=width,
        height=height,
    )


def _ideal(path: Path, data: dict, *, width: int, height: int) -> CameraModel:
    for key in ("fx", "fy", "cx", "cy", "baseline_m"):
        if not is_number(data.get(key)):
            raise RecordingError(path, f"{key!r} must be a number, not {data.get(key)!r}")
    k = np.array([[data["fx"], 0, data["cx"]], [0, data["fy"], data["cy"]], [0, 0, 1]], dtype=np.float64)
    right = StereoCalibration(
        fx=float(data["fx"]),
        fy=float(data["fy"]),
        cx=float(data["cx"]),
        cy=float(data["cy"]),
        baseline_m=float(data["baseline_m"]),
    )
    return _camera(path, k, (), right, width=width, height=height)


def _opencv(path: Path, get, *, width: int, height: int) -> CameraModel:
    def first(*keys):
        for key in keys:
            value = get(key)
            if value is not None:
                return key, value
        raise RecordingError(path, f"is missing {' or '.join(keys)}")

    k1 = _matrix(path, first("K1", "M1", "camera_matrix_left")[1], (3, 3), "K1")
    k2 = _matrix(path, first("K2", "M2", "camera_matrix_right")[1], (3, 3), "K2")
    d1 = get("D1")
    d2 = get("D2")
    rotation = _matrix(path, first("R")[1], (3, 3), "R")
    translation = _matrix(path, first("T")[1], (3,), "T")
    if not (np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-3) and np.linalg.det(rotation) > 0):
        raise RecordingError(path, "R must be a rotation matrix")
    extrinsics = np.eye(4)
    extrinsics[:3, :3], extrinsics[:3, 3] = rotation, translation
    right = StereoCalibration(
        fx=float(k2[0, 0]),
        fy=float(k2[1, 1]),
        cx=float(k2[0, 2]),
        cy=float(k2[1, 2]),
        baseline_m=float(np.linalg.norm(translation)),
        distortion=_coefficients(path, d2, "D2"),
        right_from_left=extrinsics,
    )
    return _camera(path, k1, _coefficients(path, d1, "D1"), right, width=width, height=height)


def _coefficients(path: Path, value, key: str) -> tuple[float, ...]:
    """OpenCV distortion coefficients; all zero (or absent) is the ideal pinhole, ()."""
    if value is None:
        return ()
    values = np.asarray(value, dtype=np.float64).ravel()
    if not np.all(np.isfinite(values)) or values.size not in (4, 5, 8, 12, 14):
        raise RecordingError(path, f"{key} must be 4, 5, 8, 12 or 14 finite distortion coefficients")
    return tuple(float(v) for v in values) if np.any(values) else ()


def _images(folder: Path) -> list[Path]:
    """The images in left/ or right/ of a stereo folder; one that leads outside the recording is refused."""
    found = (p for p in folder.iterdir() if p.suffix.lower() in _IMAGE_SUFFIXES)
    return sorted(p for p in found if within(folder.parent, p, listed_in=p, what="the image").is_file())


def _times(folder: Path, count: int) -> list[float]:
    path = folder / "times.txt"
    if not path.is_file():
        return [round(i / DEFAULT_RATE_HZ, 6) for i in range(count)]
    try:
        values = [
            float(line.split()[0])
            for line in path.read_text(encoding="utf-8").splitlines()
            if line.strip() and not line.startswith("#")
        ]
    except (OSError, UnicodeDecodeError, ValueError, IndexError) as error:
        raise RecordingError(path, f"must hold one timestamp per line ({error})") from None
    if len(values) < count or not all(np.isfinite(values)):
        raise RecordingError(path, f"lists {len(values)} finite timestamps for {count} frames")
    return values[:count]


def read_stereo(
    path: Path, *, intrinsics: Intrinsics | None = None, options: RecordingOptions = RecordingOptions()
) -> StreamedRecording:
    """Validate a stereo folder (or a side-by-side video with options.calibration) and index its frames."""
    if path.is_file():
        return _side_by_side(path, options=options)
    if not is_stereo_folder(path):
        raise RecordingError(
            path,
            "is not a stereo recording: expected left/, right/ and a calibration file "
            f"({', '.join(CALIBRATION_NAMES)})",
        )
    lefts, rights = _images(path / "left"), _images(path / "right")
    if not lefts:
        raise RecordingError(path / "left", "holds no images")
    if [p.stem for p in lefts] != [p.stem for p in rights]:
        missing = sorted({p.stem for p in lefts} ^ {p.stem for p in rights})[:3]
        raise RecordingError(path, f"left/ and right/ must hold the same frames; unmatched: {', '.join(missing)}")
    width, height = image_size(lefts[0])
    calibration = (
        Path(options.calibration)
        if options.calibration
        else next(path / n for n in CALIBRATION_NAMES if (path / n).is_file())
    )
    camera = read_calibration(calibration, width=width, height=height)
    if intrinsics is not None:
        fx, fy, cx, cy = intrinsics
        camera = replace(camera, fx=fx, fy=fy, cx=cx, cy=cy)
    rig = options.camera_to_body
    if rig is None and (path / "camera_to_body.json").is_file():
        from iiw.pipelines.recordings.native import _rigid_transform

        rig = _rigid_transform(
            path / "camera_to_body.json",
            json.loads((path / "camera_to_body.json").read_text(encoding="utf-8")),
            "the camera-to-body rig",
        )
    if rig is not None:
        camera = replace(camera, camera_to_body=np.asarray(rig, dtype=np.float64))
    stamps = _times(path, len(lefts))
    kept, warnings = clock_warnings(stamps, what=f"{path.name}/times.txt")
    poses, pose_warnings = _poses(path, [stamps[i] for i in kept])
    plan = [(lefts[i], rights[i], stamps[i], pose) for i, pose in zip(kept, poses, strict=False) if pose is not None]
    if not plan:
        raise RecordingError(path / "poses.txt", f"has no pose within {POSE_TOLERANCE_S} s of any frame")
    return StreamedRecording(
        path=path,
        format="stereo",
        name=path.name,
        structure={"kind": "scene", "identifier": path.name},
        camera=camera,
        skipped=len(lefts) - len(plan),
        ground_truth=None,
        sources=(),
        planned=len(plan),
        warnings=tuple(warnings + pose_warnings),
        reader=lambda: _folder_frames(plan, camera),
    )


def _poses(folder: Path, stamps: list[float]) -> tuple[list[np.ndarray | None], list[str]]:
    from iiw.pipelines.geometry.poses import interpolate_pose
    from iiw.pipelines.recordings.tum import read_pose_file

    if not (folder / "poses.txt").is_file():
        return [np.eye(4)] * len(stamps), ["no poses.txt: every frame is placed at the origin"]
    track = read_pose_file(folder / "poses.txt")
    order = np.argsort(track.timestamps)
    poses = [
        interpolate_pose(track.timestamps[order], track.poses[order], t, tolerance_s=POSE_TOLERANCE_S) for t in stamps
    ]
    missing = sum(p is None for p in poses)
    warnings = [f"skipped {missing} frame(s) with no pose within {POSE_TOLERANCE_S} s"] if missing else []
    return poses, warnings


def _folder_frames(plan, camera: CameraModel) -> Iterator[Frame]:
    for index, (left, right, stamp, pose) in enumerate(plan):
        yield Frame(
            index=index,
            timestamp=stamp,
            colour=load_colour(left, width=camera.width, height=camera.height),
            depth=None,
            body_to_world=pose.copy(),
            right=load_colour(right, width=camera.width, height=camera.height),
        )


def _side_by_side(path: Path, *, options: RecordingOptions) -> StreamedRecording:
    """A video whose frames hold the left image in their left half and the right image in their right half."""
    from iiw.pipelines.recordings.video import read_video

    if not options.calibration:
        raise RecordingError(path, "is a side-by-side stereo video; give its calibration with --calibration")
    video = read_video(path)
    if video.camera.width % 2:
        raise RecordingError(path, f"is {video.camera.width} pixels wide; a side-by-side frame has an even width")
    half = video.camera.width // 2
    camera = read_calibration(Path(options.calibration), width=half, height=video.camera.height)

    def frames() -> Iterator[Frame]:
        for frame in video.frames():
            yield Frame(
                index=frame.index,
                timestamp=frame.timestamp,
                colour=np.ascontiguousarray(frame.colour[:, :half]),
                depth=None,
                body_to_world=frame.body_to_world,
                right=np.ascontiguousarray(frame.colour[:, half:]),
            )

    return StreamedRecording(
        path=path,
        format="stereo",
        name=path.stem,
        structure={"kind": "scene", "identifier": path.stem},
        camera=camera,
        skipped=0,
        ground_truth=None,
        sources=(),
        planned=video.frame_count,
        warnings=("side-by-side video: no pose, every frame is placed at the origin",),
        reader=frames,
    )
