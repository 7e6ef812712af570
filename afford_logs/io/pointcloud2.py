"""``sensor_msgs/PointCloud2`` <-> numpy structured arrays, both directions.

A cloud is one structured array (one record per point, a field per PointField) built or viewed
whole: :func:`cloud_array_from_points` packs points and per-point fields for writing,
:func:`cloud_array_from_msg` views a decoded message's data; there is no per-point Python code.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.errors import OutputError, RecordingError
from afford_logs.io.images import uint8_data
from afford_logs.io.ros_msgs import header_stamp_ns, ros2

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"

#: numpy type code -> sensor_msgs/PointField datatype
POINTFIELD_TYPES: dict[str, int] = {
    "i1": 1,
    "u1": 2,
    "i2": 3,
    "u2": 4,
    "i4": 5,
    "u4": 6,
    "f4": 7,
    "f8": 8,
}
_POINTFIELD_CODES = {v: k for k, v in POINTFIELD_TYPES.items()}


def pack_rgb(rgb: NDArray[np.uint8]) -> NDArray[np.float32]:
    """Pack (N, 3) uint8 colours into one float32 per point, as realsense-ros / PCL do."""
    rgb = np.asarray(rgb, dtype=np.uint32)
    packed = (rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]
    return packed.astype(np.uint32).view(np.float32)


def unpack_rgb(packed: NDArray[Any]) -> NDArray[np.uint8]:
    """Return (N, 3) uint8 from the realsense-ros / PCL packed float32 ``rgb`` field."""
    bits = np.ascontiguousarray(packed).view(np.uint32)
    return np.stack([(bits >> 16) & 0xFF, (bits >> 8) & 0xFF, bits & 0xFF], axis=1).astype(np.uint8)


def cloud_array_from_points(
    points: NDArray[np.float32],
    *,
    fields: Mapping[str, NDArray[Any]] | None = None,
    rgb: NDArray[np.uint8] | None = None,
) -> NDArray[Any]:
    """Return the packed structured array of a cloud to write: x, y, z, ``fields``, ``rgb``.

    ``points`` (N, 3); each field (N,) keeps its numpy dtype (a PointField type); ``rgb``
    (N, 3) uint8 becomes the packed float32 field ``rgb``.

    Raises:
        OutputError: a field of another length or of a type PointCloud2 has not.
    """
    points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    n = len(points)
    extra = dict(fields or {})
    names = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    for name, values in extra.items():
        dt = np.asarray(values).dtype
        if dt.str[1:] not in POINTFIELD_TYPES:
            raise OutputError(f"point field {name!r} has dtype {dt}, not a PointCloud2 type")
        if len(values) != n:
            raise OutputError(f"point field {name!r} has {len(values)} values for {n} points")
        names.append((name, "<" + dt.str[1:] if dt.itemsize > 1 else dt.str))
    if rgb is not None:
        names.append(("rgb", "<f4"))
    arr = np.empty(n, dtype=np.dtype(names))
    arr["x"], arr["y"], arr["z"] = points[:, 0], points[:, 1], points[:, 2]
    for name, values in extra.items():
        arr[name] = values
    if rgb is not None:
        arr["rgb"] = pack_rgb(rgb)
    return arr


def columns_dtype(*, rgb: bool) -> np.dtype:
    """The packed point layout of :func:`cloud_array_from_columns`: x, y, z (+ rgb) float32."""
    names = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if rgb:
        names.append(("rgb", "<f4"))
    return np.dtype(names)


def cloud_array_from_columns(
    x: NDArray[np.float32],
    y: NDArray[np.float32],
    z: NDArray[np.float32],
    *,
    rgb_packed: NDArray[np.uint32] | None = None,
    out: NDArray[Any] | None = None,
) -> NDArray[Any]:
    """The array :func:`cloud_array_from_points` builds for x, y, z (+ rgb), from (N,) columns.

    ``rgb_packed`` (N,) uint32 ``0x00RRGGBB`` (see :func:`pack_rgb`). Columns written straight
    into the records: no (N, 3) points or (N, 3) colours in between. ``out``: the (N,) array
    of :func:`columns_dtype` to write them into (default: a new one).
    """
    arr = np.empty(len(x), dtype=columns_dtype(rgb=rgb_packed is not None)) if out is None else out
    names = arr.dtype.names or ()
    raw = arr.view(np.float32).reshape(len(x), len(names))
    raw[:, 0], raw[:, 1], raw[:, 2] = x, y, z
    if rgb_packed is not None:
        raw[:, 3] = np.asarray(rgb_packed, np.uint32).view(np.float32)
    return arr


def cloud_array_from_msg(msg: Any, *, topic: str = "") -> NDArray[np.void]:
    """Return a decoded PointCloud2 as a structured array of ``width * height`` points.

    The dtype comes from the message's fields (names, offsets, types, counts) and
    ``point_step``, so padding and any field order work; the data buffer is viewed, not copied
    (rows are compacted first when ``row_step`` pads them).

    Raises:
        RecordingError: an unknown field type, or fewer data bytes than the points need.
    """
    names, formats, offsets = [], [], []
    for field in msg.fields:
        code = _POINTFIELD_CODES.get(int(field.datatype))
        if code is None:
            raise RecordingError(
                f"PointCloud2 on {topic}: field {field.name!r} has unknown datatype {field.datatype}"
            )
        if int(field.count) != 1:
            code = f"({int(field.count)},){code}"
        names.append(field.name)
        formats.append((">" if msg.is_bigendian else "<") + code)
        offsets.append(int(field.offset))
    dtype = np.dtype(
        {"names": names, "formats": formats, "offsets": offsets, "itemsize": int(msg.point_step)}
    )
    width, height = int(msg.width), int(msg.height)
    n, row_bytes = width * height, width * dtype.itemsize
    data = uint8_data(msg.data)
    if height > 1 and int(msg.row_step) != row_bytes and data.size >= int(msg.row_step) * height:
        rows = data[: int(msg.row_step) * height].reshape(height, int(msg.row_step))
        data = np.ascontiguousarray(rows[:, :row_bytes]).ravel()  # drop the row padding
    if data.size < n * dtype.itemsize:
        raise RecordingError(
            f"PointCloud2 on {topic}: {data.size} data bytes, {n} points x "
            f"{dtype.itemsize} bytes expected"
        )
    return np.frombuffer(data, dtype=dtype, count=n)


def cloud_xyz(cloud: NDArray[np.void], *, topic: str = "") -> NDArray[np.float32]:
    """Return the (N, 3) float32 x, y, z of a structured cloud.

    Raises:
        RecordingError: the cloud has no x, y, z fields.
    """
    names = cloud.dtype.names or ()
    if not {"x", "y", "z"} <= set(names):
        raise RecordingError(f"PointCloud2 on {topic} has no x, y, z fields (fields: {names})")
    return np.stack([cloud["x"], cloud["y"], cloud["z"]], axis=1).astype(np.float32, copy=False)


def encode_pointcloud2(
    *,
    points: NDArray[np.float32],
    fields: Mapping[str, NDArray[Any]] | None = None,
    frame_id: str,
    stamp_ns: int,
    rgb: NDArray[np.uint8] | None = None,
) -> bytes:
    """Return the ROS 2 CDR of a ``sensor_msgs/msg/PointCloud2`` (height 1, width N, dense).

    Fields as :func:`cloud_array_from_points` packs them.
    """
    arr = cloud_array_from_points(points, fields=fields, rgb=rgb)
    return encode_cloud_array(arr, frame_id=frame_id, stamp_ns=stamp_ns)


def encode_cloud_array(arr: NDArray[Any], *, frame_id: str, stamp_ns: int) -> bytes:
    """Return the PointCloud2 CDR of ``arr`` (N,), a packed structured array, one field per
    PointField (as :func:`cloud_array_from_points` builds it).

    The message is serialised without its data, which is then spliced in: the CDR of
    ``uint8[] data`` is a uint32 length and the bytes, and only ``bool is_dense`` (no
    alignment) follows, so the clouds (5 MB at 640x480) are copied once, not three times.
    """
    head, tail = _cloud_cdr_ends(arr.dtype, len(arr), frame_id=frame_id, stamp_ns=stamp_ns)
    data = np.ascontiguousarray(arr).view(np.uint8).reshape(-1)
    return b"".join((head, data, tail))


def cloud_cdr_buffer(
    dtype: np.dtype, count: int, *, frame_id: str, stamp_ns: int
) -> tuple[bytearray, NDArray[Any]]:
    """A PointCloud2 CDR of ``count`` points of ``dtype`` with its data still to fill: the
    message (a bytearray, what :func:`encode_cloud_array` returns once filled) and the (count,)
    structured array that is its data, to write the points into in place (the cloud is then
    never copied into the message: convert's 5 MB a frame)."""
    head, tail = _cloud_cdr_ends(dtype, count, frame_id=frame_id, stamp_ns=stamp_ns)
    size = count * dtype.itemsize
    msg = bytearray(len(head) + size + len(tail))
    msg[: len(head)] = head
    msg[len(head) + size :] = tail
    # the data start is 4-aligned in the CDR (after its uint32 length): the fields are aligned
    arr = np.frombuffer(msg, dtype=dtype, count=count, offset=len(head))
    return msg, arr


def _cloud_cdr_ends(
    dtype: np.dtype, count: int, *, frame_id: str, stamp_ns: int
) -> tuple[bytes, bytes]:
    """The CDR of a PointCloud2 of ``count`` points of ``dtype`` before its data bytes (up to
    and with the data's uint32 length) and after them (``is_dense``)."""
    b = ros2()
    layout: Mapping[str, Any] = dtype.fields or {}
    pfields = [
        b.types["sensor_msgs/msg/PointField"](
            name=name,
            offset=int(layout[name][1]),
            datatype=POINTFIELD_TYPES[layout[name][0].str[1:]],
            count=1,
        )
        for name in dtype.names or ()
    ]
    msg = b.types[POINTCLOUD2](
        header=b.header(stamp_ns=stamp_ns, frame_id=frame_id),
        height=1,
        width=count,
        fields=pfields,
        is_bigendian=False,
        point_step=dtype.itemsize,
        row_step=dtype.itemsize * count,
        data=np.zeros(0, dtype=np.uint8),
        is_dense=True,
    )
    empty = b.serialize(msg, POINTCLOUD2)  # ... | uint32 0 | is_dense
    return empty[:-5] + struct.pack("<I", count * dtype.itemsize), empty[-1:]


def decode_pointcloud2(cdr: bytes | memoryview) -> tuple[NDArray[Any], str, int]:
    """Return (structured array, frame_id, stamp_ns) of a PointCloud2 CDR payload."""
    msg: Any = ros2().store.deserialize_cdr(cdr, POINTCLOUD2)
    return cloud_array_from_msg(msg), msg.header.frame_id, header_stamp_ns(msg.header)
