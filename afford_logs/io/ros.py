"""ROS message plumbing: typestores, ROS 1 -> ROS 2 conversion, tolerant Image parsing.

rosbags does the (de)serialisation. The only hand-written parser is
:func:`parse_ros1_image`, for RealSense SDK >= 2.49 bags that append a float32 ``depth_units``
after ``Image.data`` while declaring the standard ``sensor_msgs/Image`` definition.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rosbags.convert.converter import is_same_wireformat, migrate_message
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from afford_logs.errors import RecordingError

#: ROS 1 names that ROS 2 renamed (rosbags-convert does the same).
MSGTYPE_RENAMES = {"tf/msg/tfMessage": "tf2_msgs/msg/TFMessage"}


def ros1_store() -> Typestore:
    """Return a fresh ROS 1 Noetic typestore (callers may register custom types into it)."""
    return get_typestore(Stores.ROS1_NOETIC)


def ros2_store() -> Typestore:
    """Return a fresh ROS 2 Humble typestore (callers may register custom types into it)."""
    return get_typestore(Stores.ROS2_HUMBLE)


@cache
def shared_ros2_store() -> Typestore:
    """Return the process-wide ROS 2 typestore for standard types (do not register into it)."""
    return ros2_store()


def ros2_msgdef(store: Typestore, msgtype: str) -> str:
    """Return the ``ros2msg`` text of ``msgtype`` with its dependencies, as MCAP schemas hold it."""
    return store.generate_msgdef(msgtype, ros_version=2)[0]


def register_msgdef(store: Typestore, msgtype: str, msgdef: str) -> None:
    """Register ``msgtype`` (and its dependencies) from a message definition found in a bag."""
    if msgtype in store.fielddefs or not msgdef:
        return
    try:
        types = get_types_from_msg(msgdef, msgtype)
    except Exception as err:  # rosbags raises its own parse errors; any means the same here
        raise RecordingError(f"message definition of {msgtype} cannot be parsed: {err}") from err
    types = {k: v for k, v in types.items() if k not in store.fielddefs}
    types.pop("std_msgs/msg/Header", None)
    if types:
        store.register(types)


class Ros1ToRos2:
    """Convert ROS 1 serialised messages to ROS 2 CDR, registering custom types on the way."""

    def __init__(self) -> None:
        self.src = ros1_store()
        self.dst = ros2_store()
        self._converters: dict[str, Any] = {}
        self._cache: dict[str, object] = {}

    def add_type(self, msgtype: str, msgdef: str) -> str:
        """Make ``msgtype`` known on both sides; return its ROS 2 name."""
        register_msgdef(self.src, msgtype, msgdef)
        dst_type = MSGTYPE_RENAMES.get(msgtype, msgtype)
        if dst_type not in self.dst.fielddefs:
            text = self.src.generate_msgdef(msgtype, ros_version=2)[0]
            register_msgdef(self.dst, dst_type, text)
        return dst_type

    def to_cdr(self, msgtype: str, raw: bytes | memoryview) -> bytes:
        """Return the ROS 2 CDR bytes of one ROS 1 message of type ``msgtype``."""
        dst_type = MSGTYPE_RENAMES.get(msgtype, msgtype)
        conv = self._converters.get(msgtype)
        if conv is None:
            if is_same_wireformat(self.src, self.dst, msgtype, dst_type):

                def conv(data: bytes | memoryview, t: str = dst_type) -> bytes:
                    return bytes(self.dst.ros1_to_cdr(data, t))
            else:

                def conv(data: bytes | memoryview, t: str = dst_type) -> bytes:
                    msg = self.src.deserialize_ros1(data, msgtype)
                    new = migrate_message(self.src, self.dst, msgtype, t, self._cache, msg)
                    return bytes(self.dst.serialize_cdr(new, t))

            self._converters[msgtype] = conv
        return conv(raw)  # type: ignore[no-any-return]


# ---------------------------------------------------------------- images


@dataclass(frozen=True, eq=False)
class ImageMsg:
    """The fields of a ``sensor_msgs/Image`` that afford-logs uses; ``data`` is a uint8 view."""

    stamp_ns: int
    frame_id: str
    height: int
    width: int
    encoding: str
    is_bigendian: bool
    step: int
    data: NDArray[np.uint8]
    seq: int = 0
    trailing: bytes = b""


def image_from_msg(msg: Any) -> ImageMsg:
    """Build an :class:`ImageMsg` from a rosbags-deserialised ROS 1 or ROS 2 Image."""
    stamp = msg.header.stamp
    return ImageMsg(
        stamp_ns=int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec),
        frame_id=msg.header.frame_id,
        height=int(msg.height),
        width=int(msg.width),
        encoding=msg.encoding,
        is_bigendian=bool(msg.is_bigendian),
        step=int(msg.step),
        data=np.asarray(msg.data, dtype=np.uint8),
        seq=int(getattr(msg.header, "seq", 0)),
    )


def parse_ros1_image(raw: bytes | memoryview, *, topic: str = "") -> ImageMsg:
    """Parse a ROS 1 serialised ``sensor_msgs/Image``, ignoring bytes after ``data``.

    RealSense SDK >= 2.49 writes a float32 ``depth_units`` there; it is returned in
    ``trailing`` so the caller may read it.
    """
    buf = memoryview(raw)
    try:
        seq, sec, nsec, n = struct.unpack_from("<IIII", buf, 0)
        pos = 16
        frame_id = bytes(buf[pos : pos + n]).decode("utf-8", "replace")
        pos += n
        height, width, n = struct.unpack_from("<III", buf, pos)
        pos += 12
        encoding = bytes(buf[pos : pos + n]).decode("ascii", "replace")
        pos += n
        is_bigendian, step, n = struct.unpack_from("<BII", buf, pos)
        pos += 9
    except struct.error as err:
        raise RecordingError(f"image message on {topic or 'an image topic'} is truncated") from err
    if pos + n > len(buf):
        raise RecordingError(
            f"image message on {topic or 'an image topic'} is truncated: data needs {n} bytes, "
            f"{len(buf) - pos} present"
        )
    data = np.frombuffer(buf, dtype=np.uint8, count=n, offset=pos)
    return ImageMsg(
        stamp_ns=sec * 1_000_000_000 + nsec,
        frame_id=frame_id,
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=bool(is_bigendian),
        step=step,
        data=data,
        seq=seq,
        trailing=bytes(buf[pos + n :]),
    )


def trailing_depth_units(img: ImageMsg) -> float | None:
    """Return the SDK >= 2.49 ``depth_units`` float32 after ``Image.data``, if present."""
    if len(img.trailing) >= 4:
        value = struct.unpack_from("<f", img.trailing, 0)[0]
        if np.isfinite(value) and value > 0:
            return float(value)
    return None


#: depth encodings -> (dtype, kind): "raw" scaled by depth units, "m" metres
DEPTH_ENCODINGS: dict[str, tuple[str, str]] = {
    "16UC1": ("u2", "raw"),
    "mono16": ("u2", "raw"),
    "z16": ("u2", "raw"),
    "Z16": ("u2", "raw"),
    "32FC1": ("f4", "m"),
}


def image_array(img: ImageMsg, *, channels: int, dtype: str, topic: str) -> NDArray[Any]:
    """Return the image as an (H, W) or (H, W, C) array of ``dtype`` (a view where possible)."""
    dt = np.dtype(dtype).newbyteorder(">" if img.is_bigendian else "<")
    row_bytes = img.width * channels * dt.itemsize
    if img.step < row_bytes or img.data.size < img.step * img.height:
        raise RecordingError(
            f"image on {topic} has {img.data.size} bytes, expected {img.height} rows of "
            f"step {img.step} >= {row_bytes}"
        )
    rows = img.data[: img.step * img.height].reshape(img.height, img.step)[:, :row_bytes]
    arr = np.ascontiguousarray(rows).view(dt).reshape(img.height, img.width, channels)
    if dt.byteorder == ">":
        arr = arr.astype(dt.newbyteorder("="))
    return arr[:, :, 0] if channels == 1 else arr


def depth_to_metres(img: ImageMsg, *, scale: float, topic: str) -> NDArray[np.float32]:
    """Return depth in metres (H, W) float32; zero, NaN and inf become 0 (invalid)."""
    spec = DEPTH_ENCODINGS.get(img.encoding)
    if spec is None:
        known = ", ".join(sorted(DEPTH_ENCODINGS))
        raise RecordingError(
            f"depth topic {topic} has encoding {img.encoding!r}, not a depth encoding "
            f"({known}); pass --depth-topic to pick another stream"
        )
    dtype, kind = spec
    arr = image_array(img, channels=1, dtype=dtype, topic=topic)
    if kind == "raw":
        return arr.astype(np.float32) * np.float32(scale)
    depth = arr.astype(np.float32, copy=True)
    depth[~np.isfinite(depth)] = 0.0
    depth[depth < 0] = 0.0
    return depth


COLOR_ENCODINGS = {"rgb8": (3, False), "bgr8": (3, True), "rgba8": (4, False), "bgra8": (4, True)}


def color_to_rgb(img: ImageMsg, *, topic: str) -> NDArray[np.uint8] | None:
    """Return the colour image as (H, W, 3) uint8 RGB, or None for an unsupported encoding."""
    spec = COLOR_ENCODINGS.get(img.encoding.lower())
    if spec is None:
        if img.encoding.lower() in ("mono8", "y8"):
            gray = image_array(img, channels=1, dtype="u1", topic=topic)
            return np.repeat(gray[:, :, None], 3, axis=2)
        return None
    channels, bgr = spec
    arr = image_array(img, channels=channels, dtype="u1", topic=topic)[:, :, :3]
    return np.ascontiguousarray(arr[:, :, ::-1] if bgr else arr)


def quat_to_matrix(x: float, y: float, z: float, w: float) -> NDArray[np.float64]:
    """Return the 3x3 rotation of a unit quaternion."""
    q = np.array([x, y, z, w], dtype=np.float64)
    norm = float(np.linalg.norm(q))
    x, y, z, w = (q / norm) if norm > 0 else (0.0, 0.0, 0.0, 1.0)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(rot: NDArray[np.float64]) -> tuple[float, float, float, float]:
    """Return (x, y, z, w) of a 3x3 rotation matrix."""
    m = np.asarray(rot, dtype=np.float64)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = np.sqrt(trace + 1.0) * 2
        w, x = 0.25 * s, (m[2, 1] - m[1, 2]) / s
        y, z = (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        w, x = (m[2, 1] - m[1, 2]) / s, 0.25 * s
        y, z = (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        w, x = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s
        y, z = 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        w, x = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s
        y, z = (m[1, 2] + m[2, 1]) / s, 0.25 * s
    return float(x), float(y), float(z), float(w)


def transform_matrix(translation: Any, rotation: Any) -> NDArray[np.float64]:
    """Return a 4x4 matrix from ROS ``Vector3`` translation and ``Quaternion`` rotation."""
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(rotation.x, rotation.y, rotation.z, rotation.w)
    T[:3, 3] = [translation.x, translation.y, translation.z]
    return T
