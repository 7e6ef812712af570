"""Read the MCAP files afford-logs writes (``convert`` and ``infer`` outputs) for viewing.

Bytes in, numpy out: :func:`read_messages` walks an MCAP in log-time order and decodes, with
mcap_ros2, only the message types the caller asks for; the ``*_array`` helpers turn decoded
PointCloud2 / Image / CameraInfo / TFMessage objects into numpy arrays without per-point loops.
Recordings in other layouts are read by :mod:`afford_logs.io.bags`.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.errors import RecordingError
from afford_logs.types import Intrinsics

MCAP_MAGIC = b"\x89MCAP0\r\n"

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
AFFORDANCE_FRAME = "afford_logs/msg/AffordanceFrame"

# sensor_msgs/PointField datatype -> numpy dtype
_POINTFIELD_DTYPES: dict[int, str] = {
    1: "i1",
    2: "u1",
    3: "i2",
    4: "u2",
    5: "i4",
    6: "u4",
    7: "f4",
    8: "f8",
}


@dataclass(frozen=True)
class ChannelInfo:
    """One channel of an MCAP file: topic, ROS 2 message type, message count."""

    topic: str
    msgtype: str
    count: int


@dataclass(frozen=True, eq=False)
class McapMessage:
    """One message: ``msg`` is the mcap_ros2-decoded object, or None when not asked to decode."""

    topic: str
    msgtype: str
    log_time_ns: int
    msg: Any


def _check_mcap(path: Path) -> None:
    if not path.is_file():
        raise RecordingError(f"{path} does not exist or is not a file")
    with path.open("rb") as f:
        head = f.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        raise RecordingError(
            f"{path} is not an MCAP file (no MCAP magic); pass an output of "
            "`afford-logs convert` or `afford-logs infer`"
        )


def list_channels(path: str | Path) -> list[ChannelInfo]:
    """Return the channels of an MCAP file from its summary (scanning it when there is none)."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    path = Path(path)
    _check_mcap(path)
    try:
        with path.open("rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is not None and summary.statistics is not None:
                counts = summary.statistics.channel_message_counts
                return [
                    ChannelInfo(
                        topic=ch.topic,
                        msgtype=summary.schemas[ch.schema_id].name
                        if ch.schema_id in summary.schemas
                        else "",
                        count=int(counts.get(cid, 0)),
                    )
                    for cid, ch in sorted(summary.channels.items())
                ]
            found: dict[str, list[Any]] = {}
            for schema, channel, _ in reader.iter_messages(log_time_order=False):
                entry = found.setdefault(channel.topic, [schema.name if schema else "", 0])
                entry[1] += 1
            return [ChannelInfo(topic=t, msgtype=v[0], count=v[1]) for t, v in found.items()]
    except (McapError, ValueError, OSError, EOFError) as err:
        raise RecordingError(f"{path} is not a readable MCAP file: {err}") from err


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    """Return the MCAP metadata records of ``path`` (name -> string map); empty when none."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    path = Path(path)
    _check_mcap(path)
    try:
        with path.open("rb") as f:
            return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
    except (McapError, ValueError, OSError, EOFError) as err:
        raise RecordingError(f"{path} is not a readable MCAP file: {err}") from err


def _streams(metadata: dict[str, dict[str, str]]) -> list[dict[str, Any]]:
    import json

    try:
        streams = json.loads(metadata.get("afford-logs", {}).get("streams", "[]"))
    except ValueError:
        return []
    return [s for s in streams if isinstance(s, dict)] if isinstance(streams, list) else []


def depth_scales(metadata: dict[str, dict[str, str]]) -> dict[str, float]:
    """Return depth topic -> metres per raw unit from afford-logs' ``streams`` metadata."""
    out: dict[str, float] = {}
    for s in _streams(metadata):
        if s.get("depth_topic") and float(s.get("depth_scale") or 0) > 0:
            out[str(s["depth_topic"])] = float(s["depth_scale"])
    return out


def camera_info_topics(metadata: dict[str, dict[str, str]]) -> dict[str, str]:
    """Return image topic -> its CameraInfo topic from afford-logs' ``streams`` metadata."""
    out: dict[str, str] = {}
    for s in _streams(metadata):
        depth_info = s.get("camera_info_out") or s.get("info_topic")
        if s.get("depth_topic") and depth_info:
            out[str(s["depth_topic"])] = str(depth_info)
        if s.get("color_topic") and s.get("color_info_topic"):
            out[str(s["color_topic"])] = str(s["color_info_topic"])
    return out


def read_messages(
    path: str | Path,
    *,
    decode: Collection[str],
    topics: Collection[str] | None = None,
    end_ns: int | None = None,
) -> Iterator[McapMessage]:
    """Yield the messages of ``path`` in log-time order, decoding those whose type is in ``decode``.

    Messages of other types come with ``msg=None`` (their bytes are not parsed). ``end_ns``
    stops before the first message with a later log time. Raises :class:`RecordingError` on a
    file that is not MCAP, a truncated file, or a schema that cannot be parsed.
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = Path(path)
    _check_mcap(path)
    factory = DecoderFactory()
    decoders: dict[int, Any] = {}
    try:
        with path.open("rb") as f:
            reader = make_reader(f)
            for schema, channel, message in reader.iter_messages(
                topics=list(topics) if topics is not None else None
            ):
                if end_ns is not None and message.log_time > end_ns:
                    return
                msgtype = schema.name if schema is not None else ""
                msg = None
                if schema is not None and msgtype in decode:
                    decoder = decoders.get(schema.id)
                    if decoder is None:
                        decoder = factory.decoder_for(channel.message_encoding, schema)
                        if decoder is None:
                            raise RecordingError(
                                f"{path}: topic {channel.topic} ({msgtype}) is not CDR with a "
                                "ros2msg schema; afford-logs writes ROS 2 MCAP only"
                            )
                        decoders[schema.id] = decoder
                    try:
                        msg = decoder(message.data)
                    except Exception as err:  # mcap_ros2 raises plain struct/index errors
                        raise RecordingError(
                            f"{path}: message on {channel.topic} ({msgtype}) at "
                            f"{message.log_time} ns cannot be decoded: {err}"
                        ) from err
                yield McapMessage(
                    topic=channel.topic, msgtype=msgtype, log_time_ns=message.log_time, msg=msg
                )
    except (McapError, EOFError, OSError) as err:
        raise RecordingError(f"{path} is truncated or not a valid MCAP file: {err}") from err


def stamp_ns(header: Any) -> int:
    """Return a ROS 2 header stamp in nanoseconds."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def pointcloud2_array(msg: Any, *, topic: str = "") -> NDArray[np.void]:
    """Return a decoded PointCloud2 as a structured numpy array of ``width * height`` points.

    The dtype comes from the message's fields (names, offsets, types) and ``point_step``, so
    padding and any field order work; the data buffer is viewed, not copied.
    """
    names, formats, offsets = [], [], []
    for field in msg.fields:
        code = _POINTFIELD_DTYPES.get(int(field.datatype))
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
    n = int(msg.width) * int(msg.height)
    data = msg.data
    row_bytes = n * dtype.itemsize
    if int(msg.height) > 1 and int(msg.row_step) != int(msg.width) * dtype.itemsize:
        rows = np.frombuffer(data, np.uint8, count=int(msg.row_step) * int(msg.height))
        rows = rows.reshape(int(msg.height), int(msg.row_step))[
            :, : int(msg.width) * dtype.itemsize
        ]
        data = np.ascontiguousarray(rows).tobytes()
    if len(data) < row_bytes:
        raise RecordingError(
            f"PointCloud2 on {topic}: {len(data)} data bytes, {n} points x "
            f"{dtype.itemsize} bytes expected"
        )
    return np.frombuffer(data, dtype=dtype, count=n)


def cloud_xyz(cloud: NDArray[np.void], *, topic: str = "") -> NDArray[np.float32]:
    """Return the (N, 3) float32 x, y, z of a structured cloud, dropping non-finite points."""
    names = cloud.dtype.names or ()
    if not {"x", "y", "z"} <= set(names):
        raise RecordingError(f"PointCloud2 on {topic} has no x, y, z fields (fields: {names})")
    xyz = np.stack([cloud["x"], cloud["y"], cloud["z"]], axis=1).astype(np.float32, copy=False)
    return xyz


def unpack_rgb(packed: NDArray[Any]) -> NDArray[np.uint8]:
    """Return (N, 3) uint8 from the realsense-ros / PCL packed float32 ``rgb`` field."""
    bits = np.ascontiguousarray(packed).view(np.uint32)
    return np.stack([(bits >> 16) & 0xFF, (bits >> 8) & 0xFF, bits & 0xFF], axis=1).astype(np.uint8)


def camera_info_intrinsics(msg: Any) -> Intrinsics:
    """Return the :class:`Intrinsics` of a decoded ROS 2 CameraInfo."""
    k = np.asarray(msg.k, dtype=np.float64).reshape(3, 3)
    return Intrinsics(
        width=int(msg.width),
        height=int(msg.height),
        fx=float(k[0, 0]),
        fy=float(k[1, 1]),
        cx=float(k[0, 2]),
        cy=float(k[1, 2]),
        distortion_model=str(msg.distortion_model),
        distortion=tuple(float(d) for d in msg.d),
    )


def tf_edges(msg: Any) -> list[tuple[str, str, NDArray[np.float64]]]:
    """Return ``(parent, child, T_parent_child)`` for every transform of a TFMessage."""
    from afford_logs.io.ros import transform_matrix

    return [
        (
            t.header.frame_id.lstrip("/"),
            t.child_frame_id.lstrip("/"),
            transform_matrix(t.transform.translation, t.transform.rotation),
        )
        for t in msg.transforms
    ]


def image_arrays(
    msg: Any, *, topic: str, depth_scale: float = 0.001
) -> tuple[str, NDArray[Any]] | None:
    """Return ``("depth", (H, W) float32 metres)`` or ``("color", (H, W, 3) uint8)`` for an Image.

    Other encodings (for example the ground-truth id images, mono16 on ``afford_gt`` topics)
    return None: the caller decides by topic what they are.
    """
    from afford_logs.io.ros import DEPTH_ENCODINGS, ImageMsg, color_to_rgb, depth_to_metres

    data = msg.data
    img = ImageMsg(
        stamp_ns=stamp_ns(msg.header),
        frame_id=str(msg.header.frame_id),
        height=int(msg.height),
        width=int(msg.width),
        encoding=str(msg.encoding),
        is_bigendian=bool(msg.is_bigendian),
        step=int(msg.step),
        data=np.frombuffer(data, np.uint8)
        if isinstance(data, (bytes, bytearray, memoryview))
        else np.asarray(data, np.uint8),
    )
    if img.encoding in DEPTH_ENCODINGS:
        return "depth", depth_to_metres(img, scale=depth_scale, topic=topic)
    rgb = color_to_rgb(img, topic=topic)
    if rgb is not None:
        return "color", rgb
    return None
