"""``sensor_msgs/Image`` -> numpy: depth in metres, colour as RGB, ground-truth id images.

rosbags deserialises standard images; the only hand-written parser is :func:`parse_ros1_image`,
for RealSense SDK >= 2.49 bags that append a float32 ``depth_units`` after ``Image.data`` while
declaring the standard ``sensor_msgs/Image`` definition (a strict deserializer fails on them).
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.errors import RecordingError
from afford_logs.io.ros_msgs import ImageMsg, header_stamp_ns, join_ns
from afford_logs.types import GroundTruth


def uint8_data(data: Any) -> NDArray[np.uint8]:
    """Return a message's byte field as a uint8 array (rosbags: an array; mcap_ros2: bytes)."""
    if isinstance(data, (bytes, bytearray, memoryview)):
        return np.frombuffer(data, np.uint8)
    return np.asarray(data, dtype=np.uint8)


def image_from_msg(msg: Any) -> ImageMsg:
    """Build an :class:`ImageMsg` from a decoded ROS 1 or ROS 2 Image (rosbags or mcap_ros2)."""
    return ImageMsg(
        stamp_ns=header_stamp_ns(msg.header),
        frame_id=str(msg.header.frame_id),
        height=int(msg.height),
        width=int(msg.width),
        encoding=str(msg.encoding),
        is_bigendian=bool(msg.is_bigendian),
        step=int(msg.step),
        data=uint8_data(msg.data),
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
        stamp_ns=join_ns(sec, nsec),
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


GRAY_ENCODINGS = ("mono8", "y8")


def is_color_encoding(encoding: str) -> bool:
    """Whether :func:`color_to_rgb` turns images of ``encoding`` into RGB."""
    return encoding.lower() in COLOR_ENCODINGS or encoding.lower() in GRAY_ENCODINGS


def color_to_rgb(img: ImageMsg, *, topic: str) -> NDArray[np.uint8] | None:
    """Return the colour image as (H, W, 3) uint8 RGB, or None for an unsupported encoding."""
    spec = COLOR_ENCODINGS.get(img.encoding.lower())
    if spec is None:
        if img.encoding.lower() in GRAY_ENCODINGS:
            gray = image_array(img, channels=1, dtype="u1", topic=topic)
            return np.repeat(gray[:, :, None], 3, axis=2)
        return None
    channels, bgr = spec
    arr = image_array(img, channels=channels, dtype="u1", topic=topic)[:, :, :3]
    return np.ascontiguousarray(arr[:, :, ::-1] if bgr else arr)


def image_arrays(
    msg: Any, *, topic: str, depth_scale: float = 0.001
) -> tuple[str, NDArray[Any]] | None:
    """Return ``("depth", (H, W) float32 metres)`` or ``("color", (H, W, 3) uint8)`` for an Image.

    Other encodings (for example the ground-truth id images, mono16 on ``afford_gt`` topics)
    return None: the caller decides by topic what they are.
    """
    img = image_from_msg(msg)  # mcap_ros2 objects have the same fields as rosbags'
    if img.encoding in DEPTH_ENCODINGS:
        return "depth", depth_to_metres(img, scale=depth_scale, topic=topic)
    rgb = color_to_rgb(img, topic=topic)
    if rgb is not None:
        return "color", rgb
    return None


def ground_truth_of(
    object_topic: str | None,
    affordance_topic: str | None,
    recent: Mapping[str, Iterable[tuple[int, ImageMsg]]],
    stamp_ns: int,
) -> GroundTruth | None:
    """The ground truth of the depth image stamped ``stamp_ns``: the object-id and affordance
    images of the same stamp among the ``recent`` (stamp, image) of each topic, or None."""
    if not object_topic or not affordance_topic:
        return None
    obj = next((g for s, g in recent.get(object_topic, ()) if s == stamp_ns), None)
    aff = next((g for s, g in recent.get(affordance_topic, ()) if s == stamp_ns), None)
    if obj is None or aff is None:
        return None
    return GroundTruth(
        object_ids=image_array(obj, channels=1, dtype="u2", topic=object_topic),
        affordance_ids=image_array(aff, channels=1, dtype="u1", topic=affordance_topic),
    )
