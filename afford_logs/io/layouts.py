"""RealSense topic layouts and their detection from a recording's topics and types.

A layout resolves to one :class:`StreamSpec` per depth stream: which topic holds depth, where
its intrinsics, colour, extrinsics, depth units and ground truth are, and how they are encoded.
The readers in :mod:`afford_logs.io.bags` only follow a StreamSpec.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from typing import Any

from afford_logs.errors import LayoutError


class Layout(StrEnum):
    """The recording layouts afford-logs reads; all but ``AFFORD_MCAP`` it also writes.

    A closed set: code compares members, the command line and the afford-mcap metadata record
    use the values. A ``StrEnum``, so a member prints and serialises as its value.
    """

    REALSENSE_ROS1 = "realsense-ros1"
    REALSENSE_ROS2 = "realsense-ros2"
    SDK_BAG = "sdk-bag"
    SDK_BAG_249 = "sdk-bag-249"
    SDK_DB3 = "sdk-db3"
    AFFORD_MCAP = "afford-mcap"

    @property
    def is_sdk(self) -> bool:
        """A RealSense SDK recording (rs-record, RealSense Viewer), not realsense-ros."""
        return self in (Layout.SDK_BAG, Layout.SDK_BAG_249, Layout.SDK_DB3)

    @property
    def is_ros1(self) -> bool:
        """Stored in a ROS 1 ``.bag``."""
        return self in (Layout.REALSENSE_ROS1, Layout.SDK_BAG, Layout.SDK_BAG_249)

    @classmethod
    def parse(cls, name: str | Layout) -> Layout:
        """Return the member named ``name``.

        Raises:
            LayoutError: not a layout name.
        """
        try:
            return cls(name)
        except ValueError:
            choices = ", ".join(layout.value for layout in cls)
            raise LayoutError(f"unknown layout {name!r}; choose one of {choices}") from None


#: the layouts :func:`afford_logs.io.writers.write_recording` writes
WRITABLE_LAYOUTS: tuple[Layout, ...] = tuple(x for x in Layout if x is not Layout.AFFORD_MCAP)

#: name of the MCAP metadata record afford-logs writes (layout afford-mcap, docs/recordings.md)
METADATA_NAME = "afford-logs"
GT_OBJECT_SUFFIX = "/afford_gt/object_ids"
GT_AFFORDANCE_SUFFIX = "/afford_gt/affordance_ids"

_SDK_DEPTH = re.compile(
    r"^(?P<prefix>/device_(?P<dev>\d+)/sensor_(?P<sensor>\d+)/Depth_\d+)/image/data$"
)
_SDK_COLOR = re.compile(r"^(?P<prefix>/device_\d+/sensor_\d+/Color_\d+)/image/data$")
_SDK_ACCEL = re.compile(r"^(?P<prefix>/device_\d+/sensor_\d+/Accel_\d+)/imu/data$")
IMU_MSGTYPE = "sensor_msgs/msg/Imu"
#: realsense-ros accelerometer topics under the camera namespace, preferred first
#: (``accel/sample`` with separate streams, ``imu`` with ``unite_imu_method``)
ROS_ACCEL_SUFFIXES = ("/accel/sample", "/imu")
#: the SDK's depth-units option as its versions spell it (``.../option/<name>/value``)
DEPTH_UNITS_OPTIONS = ("Depth Units", "Depth_Units", "Depth units", "depth_units")
_SDK_OPTION = re.compile(r"^/device_\d+/sensor_\d+/option/(?P<name>[^/]+)/value$")
_ROS_DEPTH = re.compile(
    r"^(?P<ns>.*)/(?P<kind>depth/image_rect_raw|aligned_depth_to_color/image_raw)$"
)


@dataclass(frozen=True)
class Topic:
    """One topic of a recording: name, type (ROS 2 spelling) and message count."""

    topic: str
    msgtype: str
    count: int = 0


@dataclass(frozen=True)
class StreamSpec:
    """Where one depth stream and everything that belongs to it live in a recording.

    ``info_format``: ``camera_info`` (sensor_msgs CameraInfo, ROS 1 ``K`` or ROS 2 ``k``) or
    ``sdk-string`` (SDK 2.58 ``std_msgs/String`` ``key=value;``). ``image_parser``: ``rosbags``
    or ``tolerant`` (SDK >= 2.49 trailing float32). ``extrinsics``: ``sdk-tf`` (SDK Transform
    per stream to a reference), ``sdk-string``, ``ros`` (realsense-ros ``extrinsics/depth_to_color``
    or ``/tf_static``), ``identity`` (depth aligned to colour) or ``none``.
    ``accel_topic``: the accelerometer's ``sensor_msgs/Imu`` stream (realsense-ros
    ``accel/sample`` or ``imu``, SDK ``Accel_N/imu/data``), with its extrinsics on
    ``accel_tf_topic`` (SDK) or ``accel_extrinsics_topic`` (realsense-ros
    ``extrinsics/depth_to_accel``; else ``/tf_static``); ``R_depth_accel`` (9 values, row-major)
    once resolved (afford-mcap): rotation from the accelerometer's axes into the depth frame.
    """

    depth_topic: str
    info_topic: str | None
    info_format: str = "camera_info"
    image_parser: str = "rosbags"
    color_topic: str | None = None
    color_info_topic: str | None = None
    extrinsics: str = "none"
    depth_tf_topic: str | None = None
    color_tf_topic: str | None = None
    extrinsics_topic: str | None = None
    depth_units_topic: str | None = None
    depth_scale: float = 0.001
    gt_object_topic: str | None = None
    gt_affordance_topic: str | None = None
    points_topic: str = ""
    camera_info_out: str = ""
    color_frame_id: str | None = None
    T_color_depth: tuple[float, ...] | None = field(default=None)
    accel_topic: str | None = None
    accel_tf_topic: str | None = None
    accel_extrinsics_topic: str | None = None
    R_depth_accel: tuple[float, ...] | None = None

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-able dict (for the afford-mcap metadata record)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> StreamSpec:
        """Rebuild from :meth:`to_dict` output, ignoring unknown keys.

        Raises:
            ValueError: a field of the wrong type or value (a damaged metadata record).
        """
        if not isinstance(data, dict) or not isinstance(data.get("depth_topic"), str):
            raise ValueError("a stream without a depth_topic string")
        kwargs = {k: v for k, v in data.items() if k in cls.__dataclass_fields__}
        for key, value in kwargs.items():
            if key == "depth_scale":
                if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
                    raise ValueError(f"depth_scale {value!r} is not a positive number")
            elif key in _MATRICES:
                if value is not None:
                    matrix = tuple(float(x) for x in value)
                    if len(matrix) != _MATRICES[key] or not all(math.isfinite(x) for x in matrix):
                        raise ValueError(f"{key} is not {_MATRICES[key]} finite numbers")
                    kwargs[key] = matrix
            elif value is not None and not isinstance(value, str):
                raise ValueError(f"{key} {value!r} is not a string")
            elif value is None and key in _REQUIRED_TEXT:
                raise ValueError(f"{key} is missing")
        return cls(**kwargs)


#: the matrix fields of a StreamSpec and their number of values
_MATRICES = {"T_color_depth": 16, "R_depth_accel": 9}
_REQUIRED_TEXT = frozenset(
    ("depth_topic", "info_format", "image_parser", "extrinsics", "points_topic", "camera_info_out")
)


def _index(topics: Sequence[Topic]) -> dict[str, Topic]:
    return {t.topic: t for t in topics}


def _present(by_name: dict[str, Topic], name: str, *types: str) -> str | None:
    """``name`` when the recording has it (and, when ``types`` are given, with one of them)."""
    topic = by_name.get(name)
    if topic is None or (types and topic.msgtype not in types):
        return None
    return name


# What the SDK's topics hold, by type: its own text form (SDK 2.58 .db3) or the standard
# messages of an SDK v3 bag. A ROS 2 copy of an SDK v3 bag (rosbags-convert, as RealSense
# users make them) keeps the v3 topic names and types in a rosbag2 container, so the format of
# each stream is read from the types, not from the container.
STRING = "std_msgs/msg/String"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
TRANSFORM_TYPE = "geometry_msgs/msg/Transform"
FLOAT_TYPES = ("std_msgs/msg/Float32", "std_msgs/msg/Float64")
IMAGE_TYPE = "sensor_msgs/msg/Image"
EXTRINSICS_TYPES = ("realsense2_camera_msgs/msg/Extrinsics", "realsense2_camera/msg/Extrinsics")


def _sdk_v3_types(topics: Sequence[Topic]) -> bool:
    """Whether an SDK-named recording holds v3 messages (CameraInfo), not 2.58 strings."""
    infos = [t for t in topics if t.topic.endswith("camera_info") and "/device_" in t.topic]
    return bool(infos) and all(t.msgtype == CAMERA_INFO_TYPE for t in infos)


def _is_image(msgtype: str) -> bool:
    return msgtype.endswith("/Image") and not msgtype.endswith("/CompressedImage")


def _sdk_specs(
    topics: Sequence[Topic], layout: Layout, depth_topics: Sequence[str]
) -> list[StreamSpec]:
    by_name = _index(topics)
    colors = sorted(t.topic for t in topics if _SDK_COLOR.match(t.topic) and _is_image(t.msgtype))
    color = colors[0] if colors else None
    accels = sorted(
        t.topic for t in topics if _SDK_ACCEL.match(t.topic) and t.msgtype == IMU_MSGTYPE
    )
    accel = accels[0] if accels else None
    accel_prefix = accel[: -len("/imu/data")] if accel else None
    color_prefix = color[: -len("/image/data")] if color else None
    # the SDK 2.58 text forms, or the v3 messages (also in a ROS 2 copy of a v3 bag)
    info_types = (STRING,) if layout is Layout.SDK_DB3 else (CAMERA_INFO_TYPE,)
    tf_type = STRING if layout is Layout.SDK_DB3 else TRANSFORM_TYPE
    if layout is Layout.SDK_DB3 and _sdk_v3_types(topics):
        info_types, tf_type = (CAMERA_INFO_TYPE,), TRANSFORM_TYPE

    def info_of(stream_prefix: str) -> str | None:
        return _present(by_name, f"{stream_prefix}/info/camera_info", *info_types) or _present(
            by_name, f"{stream_prefix}/camera_info", *info_types
        )

    def tf_of(stream_prefix: str) -> str | None:
        return next(
            (
                t.topic
                for t in topics
                if t.topic.startswith(stream_prefix + "/tf/") and t.msgtype == tf_type
            ),
            None,
        )

    specs = []
    for depth in depth_topics:
        m = _SDK_DEPTH.match(depth)
        prefix = m["prefix"] if m else depth.rsplit("/image/data", 1)[0]
        device_sensor = prefix.rsplit("/", 1)[0]
        units = None
        for name in DEPTH_UNITS_OPTIONS:
            units = units or _present(
                by_name, f"{device_sensor}/option/{name}/value", *FLOAT_TYPES, STRING
            )
        color_tf = tf_of(color_prefix) if color_prefix else None
        accel_tf = tf_of(accel_prefix) if accel_prefix else None
        specs.append(
            StreamSpec(
                depth_topic=depth,
                info_topic=info_of(prefix),
                info_format="sdk-string" if info_types == (STRING,) else "camera_info",
                image_parser="tolerant" if layout is Layout.SDK_BAG_249 else "rosbags",
                color_topic=color,
                color_info_topic=info_of(color_prefix) if color_prefix else None,
                extrinsics=("sdk-string" if tf_type == STRING else "sdk-tf")
                if color_tf
                else "none",
                depth_tf_topic=tf_of(prefix),
                color_tf_topic=color_tf,
                depth_units_topic=units,
                gt_object_topic=_present(by_name, prefix + GT_OBJECT_SUFFIX, IMAGE_TYPE),
                gt_affordance_topic=_present(by_name, prefix + GT_AFFORDANCE_SUFFIX, IMAGE_TYPE),
                points_topic=f"{prefix}/points",
                camera_info_out=f"{prefix}/camera_info",
                color_frame_id=None,
                accel_topic=accel,
                accel_tf_topic=accel_tf,
            )
        )
    return specs


def _ros_specs(topics: Sequence[Topic], depth_topics: Sequence[str]) -> list[StreamSpec]:
    by_name = _index(topics)
    specs = []
    for depth in depth_topics:
        m = _ROS_DEPTH.match(depth)
        if m:
            ns, kind = m["ns"], m["kind"]
        else:
            ns, kind = depth.rsplit("/", 2)[0], "other"
        stream_ns = depth.rsplit("/", 1)[0]
        info = _present(by_name, f"{stream_ns}/camera_info", CAMERA_INFO_TYPE)
        color = _present(by_name, f"{ns}/color/image_raw", IMAGE_TYPE)
        color_info = _present(by_name, f"{ns}/color/camera_info", CAMERA_INFO_TYPE)
        aligned = kind.startswith("aligned_depth_to_color")
        ext_topic = _present(by_name, f"{ns}/extrinsics/depth_to_color", *EXTRINSICS_TYPES)
        if aligned:
            extrinsics = "identity"
        elif ext_topic or "/tf_static" in by_name:
            extrinsics = "ros"
        else:
            extrinsics = "none"
        primary = kind == "depth/image_rect_raw"
        accel = next(
            (
                ns + s
                for s in ROS_ACCEL_SUFFIXES
                if ns + s in by_name and by_name[ns + s].msgtype == IMU_MSGTYPE
            ),
            None,
        )
        specs.append(
            StreamSpec(
                depth_topic=depth,
                info_topic=info,
                color_topic=color,
                color_info_topic=color_info,
                extrinsics=extrinsics if color else "none",
                extrinsics_topic=ext_topic,
                gt_object_topic=_present(by_name, ns + GT_OBJECT_SUFFIX, IMAGE_TYPE)
                if primary
                else None,
                gt_affordance_topic=_present(by_name, ns + GT_AFFORDANCE_SUFFIX, IMAGE_TYPE)
                if primary
                else None,
                points_topic=f"{stream_ns}/points"
                if not aligned
                else f"{ns}/aligned_depth_to_color/points",
                camera_info_out=info or f"{stream_ns}/camera_info",
                accel_topic=accel,
                accel_extrinsics_topic=_present(
                    by_name, f"{ns}/extrinsics/depth_to_accel", *EXTRINSICS_TYPES
                ),
            )
        )
    return specs


def is_depth_units_topic(topic: str) -> bool:
    """Whether ``topic`` is an SDK recording's depth-units option (metres per depth unit)."""
    match = _SDK_OPTION.match(topic)
    return match is not None and match["name"] in DEPTH_UNITS_OPTIONS


def specs_from_metadata(
    meta: dict[str, str] | None, *, depth_topic: str | None, name: str
) -> tuple[list[StreamSpec], Layout | None]:
    """Return the streams and source layout of an afford-mcap from its metadata record.

    The record is the one writers add (:data:`METADATA_NAME`, see
    :meth:`afford_logs.io.bags.Recording.afford_metadata`); ``depth_topic`` keeps one stream.

    Raises:
        LayoutError: no record in file ``name``, or ``depth_topic`` is not one of its streams.
    """
    if meta is None or "streams" not in meta:
        raise LayoutError(
            f"{name} has no afford-logs metadata record; read it with "
            "--layout realsense-ros2 and --depth-topic"
        )
    try:
        specs = [StreamSpec.from_dict(d) for d in json.loads(meta["streams"])]
    except (ValueError, TypeError, AttributeError) as err:  # JSON, a field of the wrong type
        raise LayoutError(
            f"the {METADATA_NAME} metadata record of {name} is damaged "
            f"({type(err).__name__}: {' '.join(str(err).split())[:200]}); read the file with "
            "--layout realsense-ros2 and --depth-topic"
        ) from err
    if depth_topic is not None:
        specs = [s for s in specs if s.depth_topic == depth_topic]
        if not specs:
            raise LayoutError(f"depth topic {depth_topic} is not a depth stream of {name}")
    source = meta.get("source_layout", "")
    return specs, (Layout(source) if source in set(Layout) else None)


def detect_layout(topics: Sequence[Topic], *, container: str) -> Layout:
    """Return the layout name from topic names and types.

    ``container``: ``ros1`` (a .bag), ``ros2`` (rosbag2 folder or .db3) or ``mcap``.

    Raises:
        LayoutError: no known depth topic.
    """
    named = [t for t in topics if _SDK_DEPTH.match(t.topic) or _ROS_DEPTH.match(t.topic)]
    sdk = [t for t in named if _SDK_DEPTH.match(t.topic) and _is_image(t.msgtype)]
    if sdk:
        return Layout.SDK_BAG if container == "ros1" else Layout.SDK_DB3
    ros = [t for t in named if _ROS_DEPTH.match(t.topic) and _is_image(t.msgtype)]
    if ros:
        return Layout.REALSENSE_ROS1 if container == "ros1" else Layout.REALSENSE_ROS2
    if named:
        raise LayoutError(
            f"depth topic {named[0].topic} holds {named[0].msgtype or 'an unknown type'}, not "
            "sensor_msgs/Image; pass the depth topic with --depth-topic"
        )
    raise LayoutError(
        "no RealSense depth topic found (looked for */depth/image_rect_raw and "
        "/device_N/sensor_N/Depth_N/image/data); pass --depth-topic and --layout"
    )


def depth_topics_of(topics: Sequence[Topic], layout: Layout) -> list[str]:
    """Return the depth topics of a layout, primary first."""
    if layout.is_sdk:
        return sorted(t.topic for t in topics if _SDK_DEPTH.match(t.topic) and _is_image(t.msgtype))
    found = [t.topic for t in topics if _ROS_DEPTH.match(t.topic) and _is_image(t.msgtype)]
    # image_rect_raw (the sensor's own stream) before aligned_depth_to_color
    return sorted(found, key=lambda name: (name.endswith("aligned_depth_to_color/image_raw"), name))


def stream_specs(
    topics: Sequence[Topic], *, layout: Layout | str, depth_topic: str | None = None
) -> list[StreamSpec]:
    """Return the StreamSpecs of a recording in ``layout``; ``depth_topic`` picks one stream.

    Raises:
        LayoutError: unknown layout, or the depth topic is not in the recording.
    """
    layout = Layout.parse(layout)
    by_name = _index(topics)
    if depth_topic is not None:
        if depth_topic not in by_name:
            raise LayoutError(
                f"depth topic {depth_topic} is not in the recording; see `afford-logs info`"
            )
        chosen = [depth_topic]
    else:
        chosen = depth_topics_of(topics, layout)
        if not chosen:
            raise LayoutError(
                f"layout {layout} expects a depth topic the recording lacks; pass --depth-topic"
            )
    if layout.is_sdk:
        return _sdk_specs(topics, layout, chosen)
    return _ros_specs(topics, chosen)


# Which CameraInfo topics convert writes. An SDK recording keeps intrinsics in its own form
# (K-only CameraInfo under info/, or a key=value string), so convert adds a ROS 2 CameraInfo
# beside the images; a realsense-ros recording's own camera_info is carried over.


def color_info_out(spec: StreamSpec, *, source: Layout | None) -> str | None:
    """Return where convert writes the colour stream's CameraInfo, or None (it is carried).

    ``source``: the layout the recording was first written in (for an afford-mcap, its source).
    """
    if source is None or not source.is_sdk or not spec.color_topic:
        return None
    return spec.color_topic.rsplit("/image/data", 1)[0] + "/camera_info"


def writes_depth_info(spec: StreamSpec, *, source: Layout | None) -> bool:
    """Whether convert writes a CameraInfo on ``spec.camera_info_out`` (not carried as is)."""
    sdk = source is not None and source.is_sdk
    return sdk or spec.info_topic is None or spec.info_topic != spec.camera_info_out
