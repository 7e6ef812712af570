"""MCAP output: ROS 2 profile, ``cdr`` messages, ``ros2msg`` schemas.

Files written here open in Foxglove, in Rerun (``rerun file.mcap``) and with ``ros2 bag play``
without afford-logs. Point clouds are built as one numpy structured array and serialised with
``.tobytes()``; there is no per-point Python code.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from types import TracebackType
from typing import IO, TYPE_CHECKING, Any

import numpy as np
from mcap.writer import CompressionType, Writer
from numpy.typing import NDArray

from afford_logs.errors import OutputError
from afford_logs.io.layouts import METADATA_NAME
from afford_logs.io.ros import matrix_to_quat, ros2_msgdef, shared_ros2_store
from afford_logs.types import Intrinsics

if TYPE_CHECKING:
    from afford_logs.io.bags import RosMessage


__all__ = [
    "CAMERA_INFO_MSGDEF",
    "IMAGE_MSGDEF",
    "METADATA_NAME",
    "POINTCLOUD2_MSGDEF",
    "TF_MESSAGE_MSGDEF",
    "McapRos2Writer",
    "decode_pointcloud2",
    "deserialize_ros2",
    "encode_camera_info",
    "encode_image",
    "encode_pointcloud2",
    "encode_tf_message",
    "pointcloud2_array",
    "serialize_ros2",
]

_POINTFIELD = {"i1": 1, "u1": 2, "i2": 3, "u2": 4, "i4": 5, "u4": 6, "f4": 7, "f8": 8}


def msgdef_of(msgtype: str) -> str:
    """Return the ros2msg text of a standard ROS 2 message type (with dependencies)."""
    return ros2_msgdef(shared_ros2_store(), msgtype)


POINTCLOUD2_MSGDEF: str = msgdef_of("sensor_msgs/msg/PointCloud2")
CAMERA_INFO_MSGDEF: str = msgdef_of("sensor_msgs/msg/CameraInfo")
TF_MESSAGE_MSGDEF: str = msgdef_of("tf2_msgs/msg/TFMessage")
IMAGE_MSGDEF: str = msgdef_of("sensor_msgs/msg/Image")


class McapRos2Writer:
    """Write ROS 2 messages into an MCAP stream; use as a context manager.

    Schemas and channels are registered on first use: ``write(topic=..., msgtype=..., cdr=...)``
    is all a caller needs. ``msgdef`` is only needed for types the ROS 2 Humble typestore lacks.
    """

    def __init__(
        self,
        stream: IO[bytes],
        *,
        profile: str = "ros2",
        library: str = "afford-logs",
        compression: str = "lz4",
    ) -> None:
        comp = {
            "zstd": CompressionType.ZSTD,
            "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE,
        }
        self._writer = Writer(stream, compression=comp[compression])
        self._writer.start(profile=profile, library=library)
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self._sequence: dict[int, int] = {}
        self._finished = False
        self.message_count = 0

    def add_schema_text(self, msgtype: str, msgdef: str) -> int:
        """Register the ros2msg schema of ``msgtype`` (once) and return its id."""
        if msgtype not in self._schemas:
            self._schemas[msgtype] = self._writer.register_schema(
                name=msgtype, encoding="ros2msg", data=msgdef.encode()
            )
        return self._schemas[msgtype]

    def _schema_id(self, msgtype: str, msgdef: str | None) -> int:
        if msgtype in self._schemas:
            return self._schemas[msgtype]
        if msgdef is None:
            try:
                msgdef = msgdef_of(msgtype)
            except Exception as err:  # rosbags TypesysError: unknown type
                raise OutputError(
                    f"message type {msgtype} is not a standard ROS 2 type; pass its msgdef"
                ) from err
        return self.add_schema_text(msgtype, msgdef)

    def channel(
        self, topic: str, msgtype: str, *, msgdef: str | None = None, latched: bool = False
    ) -> int:
        """Register (once) and return the channel id of ``topic`` with ``msgtype``."""
        key = (topic, msgtype)
        if key not in self._channels:
            schema_id = self._schema_id(msgtype, msgdef)
            metadata = {"offered_qos_profiles": _LATCHED_QOS} if latched else {}
            self._channels[key] = self._writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=schema_id, metadata=metadata
            )
        return self._channels[key]

    def write(
        self,
        *,
        topic: str,
        msgtype: str,
        cdr: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
        msgdef: str | None = None,
    ) -> None:
        """Write one CDR-encoded message (registering schema and channel on first use)."""
        channel_id = self.channel(topic, msgtype, msgdef=msgdef, latched=topic == "/tf_static")
        seq = self._sequence.get(channel_id, 0)
        self._sequence[channel_id] = seq + 1
        self._writer.add_message(
            channel_id=channel_id,
            log_time=int(log_time_ns),
            data=cdr,
            publish_time=int(log_time_ns if publish_time_ns is None else publish_time_ns),
            sequence=seq,
        )
        self.message_count += 1

    def write_message(self, msg: RosMessage) -> None:
        """Write a :class:`afford_logs.io.bags.RosMessage` unchanged."""
        self.write(
            topic=msg.topic,
            msgtype=msg.msgtype,
            cdr=msg.cdr,
            log_time_ns=msg.log_time_ns,
            publish_time_ns=msg.publish_time_ns,
            msgdef=msg.msgdef,
        )

    def write_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write an MCAP metadata record (string map)."""
        self._writer.add_metadata(name=name, data=dict(data))

    def finish(self) -> None:
        """Write the summary and footer; the stream stays open."""
        if not self._finished:
            self._writer.finish()
            self._finished = True

    def __enter__(self) -> McapRos2Writer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.finish()


_LATCHED_QOS = (
    "- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1\n"
    "  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n"
    "  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n"
    "  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n"
    "  avoid_ros_namespace_conventions: false"
)


# ---------------------------------------------------------------- message builders


def _types() -> Any:
    return shared_ros2_store().types


def _header(stamp_ns: int, frame_id: str) -> Any:
    t = _types()
    stamp = t["builtin_interfaces/msg/Time"](
        sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)
    )
    return t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


def serialize_ros2(msg_object: object, msgtype: str) -> bytes:
    """Serialise a rosbags ROS 2 message object to little-endian CDR bytes."""
    return bytes(shared_ros2_store().serialize_cdr(msg_object, msgtype))


def deserialize_ros2(cdr: bytes | memoryview, msgtype: str) -> Any:
    """Deserialise ROS 2 CDR bytes of a standard type into a rosbags message object."""
    return shared_ros2_store().deserialize_cdr(cdr, msgtype)


def pack_rgb(rgb: NDArray[np.uint8]) -> NDArray[np.float32]:
    """Pack (N, 3) uint8 colours into one float32 per point, as realsense-ros / PCL do."""
    rgb = np.asarray(rgb, dtype=np.uint32)
    packed = (rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]
    return packed.astype(np.uint32).view(np.float32)


def pointcloud2_array(
    points: NDArray[np.float32],
    fields: Mapping[str, NDArray[Any]] | None = None,
    rgb: NDArray[np.uint8] | None = None,
) -> NDArray[Any]:
    """Return the packed structured array of a cloud: x, y, z, then ``fields``, then ``rgb``."""
    points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    n = len(points)
    extra = dict(fields or {})
    names = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    for name, values in extra.items():
        dt = np.asarray(values).dtype
        if dt.str[1:] not in _POINTFIELD:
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


def encode_pointcloud2(
    *,
    points: NDArray[np.float32],
    fields: Mapping[str, NDArray[Any]] | None = None,
    frame_id: str,
    stamp_ns: int,
    rgb: NDArray[np.uint8] | None = None,
) -> bytes:
    """Return the ROS 2 CDR of a ``sensor_msgs/msg/PointCloud2`` (height 1, width N, dense).

    ``points`` (N, 3) float32; each extra field (N,) is typed by its numpy dtype (uint8 ->
    UINT8, uint16 -> UINT16, float32 -> FLOAT32, ...); ``rgb`` (N, 3) uint8 becomes the
    packed float32 field ``rgb``.
    """
    arr = pointcloud2_array(points, fields, rgb)
    t = _types()
    dt = arr.dtype
    layout: Mapping[str, Any] = dt.fields or {}
    pfields = [
        t["sensor_msgs/msg/PointField"](
            name=name,
            offset=int(layout[name][1]),
            datatype=_POINTFIELD[layout[name][0].str[1:]],
            count=1,
        )
        for name in dt.names or ()
    ]
    msg = t["sensor_msgs/msg/PointCloud2"](
        header=_header(stamp_ns, frame_id),
        height=1,
        width=len(arr),
        fields=pfields,
        is_bigendian=False,
        point_step=dt.itemsize,
        row_step=dt.itemsize * len(arr),
        data=np.frombuffer(arr.tobytes(), dtype=np.uint8),
        is_dense=True,
    )
    return serialize_ros2(msg, "sensor_msgs/msg/PointCloud2")


def decode_pointcloud2(cdr: bytes | memoryview) -> tuple[NDArray[Any], str, int]:
    """Return (structured array, frame_id, stamp_ns) of a PointCloud2 CDR payload."""
    msg = deserialize_ros2(cdr, "sensor_msgs/msg/PointCloud2")
    inv = {v: k for k, v in _POINTFIELD.items()}
    fields = sorted(msg.fields, key=lambda f: f.offset)
    dtype = np.dtype(
        {
            "names": [f.name for f in fields],
            "formats": [
                ("<" if inv[f.datatype] not in ("u1", "i1") else "|") + inv[f.datatype]
                for f in fields
            ],
            "offsets": [f.offset for f in fields],
            "itemsize": msg.point_step,
        }
    )
    n = msg.width * msg.height
    arr = np.frombuffer(np.asarray(msg.data, dtype=np.uint8).tobytes(), dtype=dtype, count=n)
    stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    return arr, msg.header.frame_id, int(stamp)


def camera_info_msg(intr: Intrinsics, *, frame_id: str, stamp_ns: int) -> Any:
    """Return a ROS 2 CameraInfo object: k from the intrinsics, r identity, p = [k | 0]."""
    t = _types()
    k = np.array([intr.fx, 0, intr.cx, 0, intr.fy, intr.cy, 0, 0, 1], dtype=np.float64)
    p = np.array([intr.fx, 0, intr.cx, 0, 0, intr.fy, intr.cy, 0, 0, 0, 1, 0], dtype=np.float64)
    roi = t["sensor_msgs/msg/RegionOfInterest"](
        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
    )
    return t["sensor_msgs/msg/CameraInfo"](
        header=_header(stamp_ns, frame_id),
        height=intr.height,
        width=intr.width,
        distortion_model=intr.distortion_model,
        d=np.array(intr.distortion, dtype=np.float64),
        k=k,
        r=np.eye(3).ravel(),
        p=p,
        binning_x=0,
        binning_y=0,
        roi=roi,
    )


def encode_camera_info(intr: Intrinsics, *, frame_id: str, stamp_ns: int) -> bytes:
    """Return the ROS 2 CDR of ``sensor_msgs/msg/CameraInfo`` with lower-case k, r, p filled."""
    return serialize_ros2(
        camera_info_msg(intr, frame_id=frame_id, stamp_ns=stamp_ns), "sensor_msgs/msg/CameraInfo"
    )


def transform_stamped_msg(
    T_parent_child: NDArray[np.float64], *, parent: str, child: str, stamp_ns: int
) -> Any:
    """Return a ROS 2 TransformStamped: the pose of ``child`` in ``parent``."""
    t = _types()
    T = np.asarray(T_parent_child, dtype=np.float64)
    x, y, z, w = matrix_to_quat(T[:3, :3])
    return t["geometry_msgs/msg/TransformStamped"](
        header=_header(stamp_ns, parent),
        child_frame_id=child,
        transform=t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](
                x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])
            ),
            rotation=t["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
        ),
    )


def encode_tf_message(
    transforms: Iterable[tuple[str, str, NDArray[np.float64]]], *, stamp_ns: int
) -> bytes:
    """Return the ROS 2 CDR of a ``tf2_msgs/msg/TFMessage`` of (parent, child, T_parent_child)."""
    t = _types()
    msg = t["tf2_msgs/msg/TFMessage"](
        transforms=[
            transform_stamped_msg(T, parent=p, child=c, stamp_ns=stamp_ns) for p, c, T in transforms
        ]
    )
    return serialize_ros2(msg, "tf2_msgs/msg/TFMessage")


def encode_image(array: NDArray[Any], *, encoding: str, frame_id: str, stamp_ns: int) -> bytes:
    """Return the ROS 2 CDR of a ``sensor_msgs/msg/Image`` holding ``array`` (H, W[, C])."""
    arr = np.ascontiguousarray(array)
    h, w = arr.shape[:2]
    t = _types()
    msg = t["sensor_msgs/msg/Image"](
        header=_header(stamp_ns, frame_id),
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=0,
        step=arr.nbytes // h if h else 0,
        data=np.frombuffer(arr.astype(arr.dtype.newbyteorder("<"), copy=False).tobytes(), np.uint8),
    )
    return serialize_ros2(msg, "sensor_msgs/msg/Image")


def metadata_json(value: Any) -> str:
    """Encode a value for an MCAP metadata string map."""
    return json.dumps(value, separators=(",", ":"))
