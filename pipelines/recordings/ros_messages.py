"""Decoding deserialised ROS messages (rosbags dataclasses, ROS 1 or ROS 2) into IIW's arrays.

Images: sensor_msgs/Image (rgb8, bgr8, rgba8, bgra8, mono8, mono16, 8UC1, 8UC3, 16UC1, 32FC1) and
sensor_msgs/CompressedImage (JPEG or PNG; image_transport's compressedDepth). Poses: geometry_msgs/PoseStamped,
PoseWithCovarianceStamped, TransformStamped, Transform, nav_msgs/Odometry and tf2_msgs/TFMessage.
"""

from __future__ import annotations

import struct

import cv2
import numpy as np

from iiw.pipelines.errors import ParameterError
from iiw.pipelines.frames import check_position
from iiw.pipelines.geometry.poses import pose_matrix

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
POSE_TYPES = (
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/TransformStamped",
    "geometry_msgs/msg/Transform",
)
TF = "tf2_msgs/msg/TFMessage"
IMAGE_TYPES = (IMAGE, COMPRESSED)

_CHANNELS = {
    "rgb8": 3,
    "bgr8": 3,
    "rgba8": 4,
    "bgra8": 4,
    "mono8": 1,
    "8UC1": 1,
    "8UC3": 3,
    "8UC4": 4,
    "mono16": 1,
    "16UC1": 1,
    "32FC1": 1,
}
_SAMPLE = {"mono16": np.uint16, "16UC1": np.uint16, "32FC1": np.float32}
COLOUR_ENCODINGS = ("rgb8", "bgr8", "rgba8", "bgra8", "mono8", "8UC1", "8UC3", "8UC4", "mono16")
DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")


class MessageError(ValueError):
    """A message that cannot be turned into an image or pose; the reader adds the topic and the message number."""


def stamp_seconds(stamp) -> float:
    """A ROS time (ROS 1 and ROS 2 both deserialise to sec and nanosec) in seconds."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def image_encoding(message, msgtype: str) -> str:
    """The encoding named by an Image, or the format string of a CompressedImage."""
    return message.encoding if msgtype == IMAGE else message.format


def stated_size(message) -> tuple[int, int] | None:
    """(width, height) stated by an Image; None for a CompressedImage, whose size is known only once decoded."""
    return (int(message.width), int(message.height)) if hasattr(message, "width") else None


def _raw_image(message) -> np.ndarray:
    """(H, W) or (H, W, C) array of a sensor_msgs/Image, honouring its row step and byte order."""
    encoding = message.encoding
    if encoding not in _CHANNELS:
        raise MessageError(f"has image encoding {encoding!r}; IIW reads {', '.join(_CHANNELS)}")
    height, width, channels = int(message.height), int(message.width), _CHANNELS[encoding]
    dtype = np.dtype(_SAMPLE.get(encoding, np.uint8)).newbyteorder(">" if message.is_bigendian else "<")
    row_bytes = width * channels * dtype.itemsize
    data = np.asarray(message.data, dtype=np.uint8)
    if height <= 0 or width <= 0 or message.step < row_bytes or data.size < message.step * (height - 1) + row_bytes:
        raise MessageError(
            f"is a truncated {width}x{height} {encoding} image ({data.size} bytes, row step {message.step})"
        )
    rows = np.lib.stride_tricks.as_strided(data, shape=(height, row_bytes), strides=(int(message.step), 1))
    image = np.ascontiguousarray(rows).view(dtype).reshape(height, width, channels)
    image = image.astype(dtype.newbyteorder("="))
    return image[:, :, 0] if channels == 1 else image


def _decode_compressed(message) -> np.ndarray:
    data = np.asarray(message.data, dtype=np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if image is None:
        raise MessageError(f"is a CompressedImage ({message.format!r}) that does not decode as JPEG or PNG")
    return image


def decode_colour(message, msgtype: str) -> np.ndarray:
    """(H, W, 3) uint8 RGB from an Image or CompressedImage message."""
    if msgtype == COMPRESSED:
        image = _decode_compressed(message)
        order = "bgr"  # OpenCV decodes JPEG and PNG to BGR
    else:
        if message.encoding not in COLOUR_ENCODINGS:
            raise MessageError(
                f"has encoding {message.encoding!r}, not a colour encoding ({', '.join(COLOUR_ENCODINGS)})"
            )
        image = _raw_image(message)
        order = "bgr" if message.encoding.startswith("bgr") else "rgb"
    if image.dtype == np.uint16:
        image = np.round(image.astype(np.float32) * (255.0 / max(int(image.max()), 1))).astype(np.uint8)
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    if image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2RGB if order == "bgr" else cv2.COLOR_RGBA2RGB)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB) if order == "bgr" else np.ascontiguousarray(image)


def decode_depth(message, msgtype: str, *, metres_per_unit: float) -> np.ndarray:
    """(H, W) float32 metres, 0 where there is no depth, from a 16-bit or float depth image.

    metres_per_unit scales 16-bit samples (0.001 for millimetres); 32-bit float samples are metres already.
    """
    if msgtype == COMPRESSED:
        image = _decode_compressed_depth(message)
    else:
        if message.encoding not in DEPTH_ENCODINGS:
            raise MessageError(
                f"has encoding {message.encoding!r}, not a depth encoding ({', '.join(DEPTH_ENCODINGS)})"
            )
        image = _raw_image(message)
    if image.ndim != 2:
        raise MessageError("is a depth image with more than one channel")
    if image.dtype == np.uint16:
        return image.astype(np.float32) * np.float32(metres_per_unit)
    if image.dtype != np.float32:
        raise MessageError(f"is a depth image of {image.dtype} samples; expected 16-bit or 32-bit float")
    metres = image.astype(np.float32)
    metres[~np.isfinite(metres) | (metres < 0)] = 0.0
    return metres


def _decode_compressed_depth(message) -> np.ndarray:
    """image_transport's compressedDepth: a 12-byte header (format, quantisation a, b) then a PNG."""
    data = bytes(np.asarray(message.data, dtype=np.uint8))
    if "compressedDepth" not in message.format:
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED) if data else None
        if image is None or image.dtype != np.uint16:
            raise MessageError(f"is a CompressedImage ({message.format!r}) that is not a 16-bit PNG depth image")
        return image
    if len(data) < 12:
        raise MessageError("is a compressedDepth image shorter than its 12-byte header")
    _format, quant_a, quant_b = struct.unpack("<iff", data[:12])
    image = cv2.imdecode(np.frombuffer(data[12:], np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None or image.dtype != np.uint16:
        raise MessageError("is a compressedDepth image whose PNG payload does not decode as 16-bit")
    if message.format.split(";")[0].strip() == "32FC1":
        # Stored as quantised inverse depth: value = a / depth + b.
        metres = np.zeros(image.shape, np.float32)
        valid = image > quant_b
        metres[valid] = quant_a / (image[valid].astype(np.float32) - quant_b)
        return metres
    return image


def camera_info(message) -> dict:
    """fx, fy, cx, cy (pixels), width, height and frame_id of a CameraInfo (ROS 1 'K' or ROS 2 'k')."""
    k = np.asarray(message.k if hasattr(message, "k") else message.K, dtype=np.float64)
    if k.size != 9 or not np.all(np.isfinite(k)) or k[0] <= 0 or k[4] <= 0:
        raise MessageError(f"is a CameraInfo whose K matrix {k.tolist()} has no positive focal lengths")
    width, height = int(message.width), int(message.height)
    if width <= 0 or height <= 0:
        raise MessageError(f"is a CameraInfo of size {width}x{height}")
    d = np.asarray(message.d if hasattr(message, "d") else message.D, dtype=np.float64)
    if not np.all(np.isfinite(d)):
        raise MessageError("is a CameraInfo with non-finite distortion coefficients")
    # plumb_bob and rational_polynomial are OpenCV's own coefficient order; all-zero means an ideal pinhole.
    distortion = tuple(float(v) for v in d) if np.any(d) else ()
    return {
        "fx": float(k[0]),
        "fy": float(k[4]),
        "cx": float(k[2]),
        "cy": float(k[5]),
        "width": width,
        "height": height,
        "frame_id": message.header.frame_id,
        "distortion": distortion,
    }


def transform_matrix(transform) -> np.ndarray:
    """(4, 4) float64 from a geometry_msgs/Transform (translation, rotation) or Pose (position, orientation)."""
    if hasattr(transform, "translation"):
        t, q = transform.translation, transform.rotation
    else:
        t, q = transform.position, transform.orientation
    translation = np.array([t.x, t.y, t.z], dtype=np.float64)
    quaternion = np.array([q.x, q.y, q.z, q.w], dtype=np.float64)
    if not (np.all(np.isfinite(translation)) and np.all(np.isfinite(quaternion))) or np.linalg.norm(quaternion) < 1e-9:
        raise MessageError("holds a pose that is not finite or whose quaternion is zero")
    try:
        check_position("position", translation)
    except ParameterError as error:
        raise MessageError(f"holds a pose whose {error}") from None
    return pose_matrix(translation, quaternion)


def pose_of(message, msgtype: str) -> tuple[float | None, np.ndarray, str | None, str | None]:
    """(stamp seconds or None, (4, 4) pose, parent frame, child frame) of a pose-carrying message."""
    if msgtype == "geometry_msgs/msg/PoseStamped":
        return stamp_seconds(message.header.stamp), transform_matrix(message.pose), message.header.frame_id, None
    if msgtype in ("geometry_msgs/msg/PoseWithCovarianceStamped", "nav_msgs/msg/Odometry"):
        child = getattr(message, "child_frame_id", None) or None
        return stamp_seconds(message.header.stamp), transform_matrix(message.pose.pose), message.header.frame_id, child
    if msgtype == "geometry_msgs/msg/TransformStamped":
        return (
            stamp_seconds(message.header.stamp),
            transform_matrix(message.transform),
            message.header.frame_id,
            message.child_frame_id,
        )
    if msgtype == "geometry_msgs/msg/Transform":
        return None, transform_matrix(message), None, None
    raise MessageError(f"is a {msgtype}, not a pose message")
