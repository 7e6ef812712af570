"""Write RealSense-style recordings in every layout afford-logs reads, like the real tools do.

Containers come from rosbags' writers (ROS 1 bag; rosbag2 with sqlite3 or mcap storage) and
message definitions from its typestores. Topic names, types and quirks follow realsense-ros
(ROS 1 and ROS 2) and librealsense's recorders (SDK v3 bag before and after 2.49, SDK 2.58
``.db3``). Ground truth goes on ``<ns>/afford_gt/object_ids`` (mono16) and
``<ns>/afford_gt/affordance_ids`` (mono8), stamped like the depth image; see docs/recordings.md.
"""

from __future__ import annotations

import shutil
import struct
import sys
from collections.abc import Iterable, Iterator, Sized
from dataclasses import replace
from itertools import chain
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2

from afford_logs.atomic import atomic_output
from afford_logs.errors import OutputError
from afford_logs.io.camera import (
    rs_extrinsics_of,
    sdk_extrinsics_string,
    sdk_intrinsics,
    sdk_intrinsics_string,
)
from afford_logs.io.layouts import (
    GT_AFFORDANCE_SUFFIX,
    GT_OBJECT_SUFFIX,
    WRITABLE_LAYOUTS,
    Layout,
)
from afford_logs.io.ros import register_msgdef, ros1_store, ros2_store
from afford_logs.io.ros_msgs import MessageBuilder
from afford_logs.types import DepthFrame, Intrinsics

ROS1_NS = "/camera"
ROS2_NS = "/camera/camera"
SDK_DEPTH = "/device_0/sensor_0/Depth_0"
SDK_COLOR = "/device_0/sensor_1/Color_0"
SDK_ACCEL = "/device_0/sensor_2/Accel_0"
SDK_FILE_VERSION = 3
ACCEL_FRAME_ID = "camera_accel_optical_frame"


def accel_extrinsics() -> NDArray[np.float64]:
    """``T_accel_depth`` (4, 4) of a D435i: depth optical frame -> accelerometer frame.

    The IMU's axes are the depth optical frame's (realsense-ros and the SDK report them so),
    the chip a few millimetres off the left imager.
    """
    T = np.eye(4)
    T[:3, 3] = (-0.0059, 0.0052, 0.0117)
    return T


# Message definitions of the vendor types, field for field as realsense-ros and librealsense
# declare them (the real tools store these texts in their bags).
STREAM_INFO_MSG = "uint32 fps\nstring encoding\nbool is_recommended\n"
EXTRINSICS_ROS1_MSG = "std_msgs/Header header\nfloat64[9] rotation\nfloat64[3] translation\n"
EXTRINSICS_ROS2_MSG = "float64[9] rotation\nfloat64[3] translation\n"

_LATCH = [
    Qos(
        QosHistory.KEEP_LAST,
        1,
        QosReliability.RELIABLE,
        QosDurability.TRANSIENT_LOCAL,
        QosTime(0, 0),
        QosTime(0, 0),
        QosLiveliness.AUTOMATIC,
        QosTime(0, 0),
        avoid_ros_namespace_conventions=False,
    )
]


def _five_coefficients(intr: Intrinsics) -> Intrinsics:
    """The tools always write five distortion coefficients (zeros when there are none)."""
    return intr if intr.distortion else replace(intr, distortion=(0.0,) * 5)


class _Sink:
    """One open container: add topics once, write message objects (or raw bytes)."""

    def __init__(self, writer: Writer1 | Writer2, m: MessageBuilder) -> None:
        self.writer = writer
        self.m = m
        self.store = m.store
        self.ros2 = m.ros2
        self.conns: dict[str, Any] = {}

    def conn(self, topic: str, msgtype: str, *, latched: bool = False) -> Any:
        if topic not in self.conns:
            if self.ros2:
                self.conns[topic] = self.writer.add_connection(  # type: ignore[call-arg]
                    topic,
                    msgtype,
                    typestore=self.store,
                    offered_qos_profiles=_LATCH if latched else [],
                )
            else:
                self.conns[topic] = self.writer.add_connection(  # type: ignore[call-arg]
                    topic,
                    msgtype,
                    typestore=self.store,
                    callerid="/afford_logs",
                    latching=1 if latched else None,
                )
        return self.conns[topic]

    def write(
        self, topic: str, msgtype: str, t_ns: int, msg: Any, *, latched: bool = False
    ) -> None:
        self.write_raw(topic, msgtype, t_ns, self.m.serialize(msg, msgtype), latched=latched)

    def write_raw(
        self, topic: str, msgtype: str, t_ns: int, raw: bytes, *, latched: bool = False
    ) -> None:
        self.writer.write(self.conn(topic, msgtype, latched=latched), int(t_ns), raw)


def _depth_raw(depth_m: NDArray[np.float32], scale: float) -> NDArray[np.uint16]:
    depth = np.nan_to_num(np.asarray(depth_m, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    return np.clip(np.rint(depth / scale), 0, 65535).astype(np.uint16)


def _pose_inv(T: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _camera_info(
    m: MessageBuilder,
    intr: Intrinsics,
    *,
    stamp_ns: int,
    frame_id: str,
    seq: int = 0,
    k_only: bool = False,
) -> Any:
    return m.camera_info(
        _five_coefficients(intr), stamp_ns=stamp_ns, frame_id=frame_id, seq=seq, k_only=k_only
    )


def _progress(frames: Iterable[DepthFrame], progress: bool, desc: str) -> Iterator[DepthFrame]:
    if not progress:
        yield from frames
        return
    from tqdm import tqdm

    total = len(frames) if isinstance(frames, Sized) else None
    yield from tqdm(frames, total=total, desc=desc, unit="frame", file=sys.stderr, leave=False)


# ---------------------------------------------------------------- realsense-ros


def _write_ros_extrinsics(
    sink: _Sink, topic: str, T: NDArray[np.float64], *, first: DepthFrame, frame_id: str
) -> None:
    """A realsense-ros ``extrinsics/depth_to_*`` message (latched) of ``T`` (4, 4)."""
    m = sink.m
    ext_type = (
        "realsense2_camera_msgs/msg/Extrinsics" if m.ros2 else "realsense2_camera/msg/Extrinsics"
    )
    register_msgdef(m.store, ext_type, EXTRINSICS_ROS2_MSG if m.ros2 else EXTRINSICS_ROS1_MSG)
    rotation, translation = rs_extrinsics_of(T)
    fields = {"rotation": rotation, "translation": translation}
    if not m.ros2:
        fields["header"] = m.header(stamp_ns=first.stamp_ns, frame_id=frame_id)
    ext = m.types[ext_type](**fields)
    sink.write(topic, ext_type, first.log_time_ns, ext, latched=True)


def _write_realsense_ros(
    sink: _Sink, frames: Iterator[DepthFrame], ns: str, T_accel_depth: NDArray[np.float64]
) -> int:
    m = sink.m
    first = next(frames, None)
    if first is None:
        raise OutputError("no frames to write")
    depth_frame = first.frame_id or "camera_depth_optical_frame"
    color_frame = first.color_frame_id or "camera_color_optical_frame"
    t0 = first.log_time_ns
    edges = []  # /tf_static: the pose of each other optical frame in the depth optical frame
    if first.color is not None and first.T_color_depth is not None:
        T = np.asarray(first.T_color_depth, dtype=np.float64)
        _write_ros_extrinsics(
            sink, f"{ns}/extrinsics/depth_to_color", T, first=first, frame_id=depth_frame
        )
        edges.append((depth_frame, color_frame, _pose_inv(T)))
    if first.accel_mps2 is not None:
        _write_ros_extrinsics(
            sink, f"{ns}/extrinsics/depth_to_accel", T_accel_depth, first=first,
            frame_id=depth_frame,
        )  # fmt: skip
        edges.append((depth_frame, ACCEL_FRAME_ID, _pose_inv(T_accel_depth)))
    if edges:
        tf = m.tf_message(edges, stamp_ns=first.stamp_ns)
        sink.write("/tf_static", "tf2_msgs/msg/TFMessage", t0, tf, latched=True)
    R_accel_depth = T_accel_depth[:3, :3]
    n = 0
    for f in chain([first], frames):
        t, stamp, seq = f.log_time_ns, f.stamp_ns, f.index
        fid = f.frame_id or depth_frame
        depth = _depth_raw(f.depth_m, 0.001)  # realsense-ros depth is always mm
        sink.write(
            f"{ns}/depth/image_rect_raw",
            "sensor_msgs/msg/Image",
            t,
            m.image(depth, encoding="16UC1", stamp_ns=stamp, frame_id=fid, seq=seq),
        )
        sink.write(
            f"{ns}/depth/camera_info",
            "sensor_msgs/msg/CameraInfo",
            t,
            _camera_info(m, f.intrinsics, stamp_ns=stamp, frame_id=fid, seq=seq),
        )
        if f.color is not None and f.color_intrinsics is not None:
            cfid = f.color_frame_id or color_frame
            sink.write(
                f"{ns}/color/image_raw",
                "sensor_msgs/msg/Image",
                t,
                m.image(f.color, encoding="rgb8", stamp_ns=stamp, frame_id=cfid, seq=seq),
            )
            sink.write(
                f"{ns}/color/camera_info",
                "sensor_msgs/msg/CameraInfo",
                t,
                _camera_info(m, f.color_intrinsics, stamp_ns=stamp, frame_id=cfid, seq=seq),
            )
        if f.accel_mps2 is not None:
            imu = m.imu(R_accel_depth @ f.accel_mps2, stamp_ns=stamp, frame_id=ACCEL_FRAME_ID,
                        seq=seq)  # fmt: skip
            sink.write(f"{ns}/accel/sample", "sensor_msgs/msg/Imu", t, imu)
        _write_gt(sink, f, ns, fid)
        n += 1
    return n


def _write_gt(sink: _Sink, f: DepthFrame, ns: str, frame_id: str) -> None:
    if f.ground_truth is None:
        return
    gt = f.ground_truth
    for suffix, ids, encoding in (
        (GT_OBJECT_SUFFIX, gt.object_ids.astype(np.uint16), "mono16"),
        (GT_AFFORDANCE_SUFFIX, gt.affordance_ids.astype(np.uint8), "mono8"),
    ):
        img = sink.m.image(
            ids, encoding=encoding, stamp_ns=f.stamp_ns, frame_id=frame_id, seq=f.index
        )
        sink.write(ns + suffix, "sensor_msgs/msg/Image", f.log_time_ns, img)


# ---------------------------------------------------------------- RealSense SDK


_DEVICE_INFO = {
    "Name": "Intel RealSense D435",
    "Serial Number": "000000000000",
    "Firmware Version": "05.09.14.00",
    "Product Id": "0B07",
    "Library Version": "2.50.0",
}


_DEPTH_UNITS_TEXT = "Number of meters represented by a single depth unit"


def _sdk_units(f: DepthFrame) -> float:
    return float(f.depth_scale) if f.depth_scale and f.depth_scale > 0 else 0.001


# (sensor, its name, stream, StreamInfo encoding) of the two streams the SDK writers record
_SDK_DEPTH_STREAM = ("/device_0/sensor_0", "Stereo Module", SDK_DEPTH, "mono16")
_SDK_COLOR_STREAM = ("/device_0/sensor_1", "RGB Camera", SDK_COLOR, "rgb8")


def _write_sdk_bag_stream(sink: _Sink, which: tuple[str, str, str, str], intr: Intrinsics) -> None:
    """The static topics of one SDK v3 sensor and stream: names, StreamInfo, K-only CameraInfo."""
    sensor, sensor_name, stream, encoding = which
    m = sink.m
    sink.write(
        f"{sensor}/info", "diagnostic_msgs/msg/KeyValue", 0, m.key_value("Name", sensor_name)
    )
    info = m.types["realsense_msgs/msg/StreamInfo"](fps=30, encoding=encoding, is_recommended=True)
    sink.write(f"{stream}/info", "realsense_msgs/msg/StreamInfo", 0, info)
    camera_info = _camera_info(m, sdk_intrinsics(intr), stamp_ns=0, frame_id="", k_only=True)
    sink.write(f"{stream}/info/camera_info", "sensor_msgs/msg/CameraInfo", 0, camera_info)


def _write_sdk_bag_image(
    sink: _Sink, topic: str, image: Any, t_ns: int, *, trailing: float | None
) -> None:
    raw = sink.m.serialize(image, "sensor_msgs/msg/Image")
    if trailing is not None:  # SDK >= 2.49: float32 depth_units after Image.data, same definition
        raw += struct.pack("<f", trailing)
    sink.write_raw(topic, "sensor_msgs/msg/Image", t_ns, raw)


def _write_sdk_bag(
    sink: _Sink,
    frames: Iterator[DepthFrame],
    *,
    trailing: bool,
    T_accel_depth: NDArray[np.float64],
) -> int:
    first = next(frames, None)
    if first is None:
        raise OutputError("no frames to write")
    m = sink.m
    register_msgdef(m.store, "realsense_msgs/msg/StreamInfo", STREAM_INFO_MSG)
    info = dict(_DEVICE_INFO, **({} if trailing else {"Library Version": "2.48.0"}))
    version = m.types["std_msgs/msg/UInt32"](data=SDK_FILE_VERSION)
    sink.write("/file_version", "std_msgs/msg/UInt32", 0, version)
    for key, value in info.items():
        sink.write("/device_0/info", "diagnostic_msgs/msg/KeyValue", 0, m.key_value(key, value))
    _write_sdk_bag_stream(sink, _SDK_DEPTH_STREAM, first.intrinsics)
    option = "/device_0/sensor_0/option/Depth Units"
    units = m.types["std_msgs/msg/Float32"](data=_sdk_units(first))
    sink.write(f"{option}/value", "std_msgs/msg/Float32", 0, units)
    sink.write(f"{option}/description", "std_msgs/msg/String", 0, m.string(_DEPTH_UNITS_TEXT))
    sink.write(f"{SDK_DEPTH}/tf/0", "geometry_msgs/msg/Transform", 0, m.transform(np.eye(4)))
    color = first.color is not None and first.color_intrinsics is not None
    if first.color is not None and first.color_intrinsics is not None:
        _write_sdk_bag_stream(sink, _SDK_COLOR_STREAM, first.color_intrinsics)
        T = first.T_color_depth if first.T_color_depth is not None else np.eye(4)
        # librealsense stores the extrinsics reference (depth) -> stream (colour)
        sink.write(f"{SDK_COLOR}/tf/0", "geometry_msgs/msg/Transform", 0, m.transform(T))
    if first.accel_mps2 is not None:  # a D435i's motion module: sensor 2, the accelerometer
        sink.write(
            "/device_0/sensor_2/info", "diagnostic_msgs/msg/KeyValue", 0,
            m.key_value("Name", "Motion Module"),
        )  # fmt: skip
        info = m.types["realsense_msgs/msg/StreamInfo"](
            fps=63, encoding="MOTION_XYZ32F", is_recommended=True
        )
        sink.write(f"{SDK_ACCEL}/info", "realsense_msgs/msg/StreamInfo", 0, info)
        sink.write(
            f"{SDK_ACCEL}/tf/0", "geometry_msgs/msg/Transform", 0, m.transform(T_accel_depth)
        )
    n = 0
    for f in chain([first], frames):
        t, scale = f.log_time_ns, _sdk_units(f)
        depth = m.image(
            _depth_raw(f.depth_m, scale),
            encoding="mono16",
            stamp_ns=f.stamp_ns,
            frame_id="0",
            seq=f.index,
        )
        _write_sdk_bag_image(
            sink, f"{SDK_DEPTH}/image/data", depth, t, trailing=scale if trailing else None
        )
        for key, value in (
            ("Frame Counter", str(f.index)),
            ("Time Of Arrival", str(f.stamp_ns // 1_000_000)),
        ):
            kv = m.key_value(key, value)
            sink.write(f"{SDK_DEPTH}/image/metadata", "diagnostic_msgs/msg/KeyValue", t, kv)
        if color and f.color is not None:
            cimg = m.image(f.color, encoding="rgb8", stamp_ns=f.stamp_ns, frame_id="0", seq=f.index)
            _write_sdk_bag_image(
                sink, f"{SDK_COLOR}/image/data", cimg, t, trailing=0.0 if trailing else None
            )
        if f.accel_mps2 is not None:
            imu = m.imu(T_accel_depth[:3, :3] @ f.accel_mps2, stamp_ns=f.stamp_ns, frame_id="0",
                        seq=f.index)  # fmt: skip
            sink.write(f"{SDK_ACCEL}/imu/data", "sensor_msgs/msg/Imu", t, imu)
        _write_gt(sink, f, SDK_DEPTH, "0")
        n += 1
    return n


def _write_sdk_db3(sink: _Sink, frames: Iterator[DepthFrame]) -> int:
    first = next(frames, None)
    if first is None:
        raise OutputError("no frames to write")
    m, S = sink.m, "std_msgs/msg/String"
    version = m.types["std_msgs/msg/UInt32"](data=SDK_FILE_VERSION)
    sink.write("/file_version", "std_msgs/msg/UInt32", 0, version)
    info = dict(_DEVICE_INFO, **{"Library Version": "2.58.0"})
    sink.write("/device_0/info", S, 0, m.string(";".join(f"{k}={v}" for k, v in info.items())))
    sink.write("/device_0/sensor_0/info", S, 0, m.string("Name=Stereo Module"))
    sink.write(f"{SDK_DEPTH}/info", S, 0, m.string("encoding=Z16;fps=30"))
    depth_info = m.string(sdk_intrinsics_string(first.intrinsics))
    sink.write(f"{SDK_DEPTH}/info/camera_info", S, 0, depth_info)
    option = "/device_0/sensor_0/option/Depth_Units"
    sink.write(f"{option}/value", S, 0, m.string(f"{_sdk_units(first):.6f}"))
    sink.write(f"{option}/description", S, 0, m.string(_DEPTH_UNITS_TEXT))
    sink.write(f"{SDK_DEPTH}/tf/0", S, 0, m.string(sdk_extrinsics_string(np.eye(4))))
    edges = [("ref_0", "Depth_0", np.eye(4))]
    color = first.color is not None and first.color_intrinsics is not None
    if first.color is not None and first.color_intrinsics is not None:
        sink.write("/device_0/sensor_1/info", S, 0, m.string("Name=RGB Camera"))
        sink.write(f"{SDK_COLOR}/info", S, 0, m.string("encoding=RGB8;fps=30"))
        color_info = m.string(sdk_intrinsics_string(first.color_intrinsics))
        sink.write(f"{SDK_COLOR}/info/camera_info", S, 0, color_info)
        T = np.asarray(first.T_color_depth if first.T_color_depth is not None else np.eye(4))
        sink.write(f"{SDK_COLOR}/tf/0", S, 0, m.string(sdk_extrinsics_string(T)))
        edges.append(("ref_0", "Color_0", _pose_inv(T)))
    tf = m.tf_message(edges, stamp_ns=0)
    sink.write("/tf_static", "tf2_msgs/msg/TFMessage", 0, tf, latched=True)
    n = 0
    for f in chain([first], frames):
        t, scale = f.log_time_ns, _sdk_units(f)
        depth = m.image(
            _depth_raw(f.depth_m, scale), encoding="mono16", stamp_ns=f.stamp_ns, frame_id="Depth_0"
        )
        sink.write(f"{SDK_DEPTH}/image/data", "sensor_msgs/msg/Image", t, depth)
        meta = (
            f"Frame Counter={f.index};Time Of Arrival={f.stamp_ns // 1_000_000};"
            f"Depth Units={scale:.6f};"
        )
        sink.write(f"{SDK_DEPTH}/image/metadata", S, t, m.string(meta))
        if color and f.color is not None:
            cimg = m.image(f.color, encoding="rgb8", stamp_ns=f.stamp_ns, frame_id="Color_0")
            sink.write(f"{SDK_COLOR}/image/data", "sensor_msgs/msg/Image", t, cimg)
        _write_gt(sink, f, SDK_DEPTH, "Depth_0")
        n += 1
    return n


# ---------------------------------------------------------------- entry point


_SUFFIXES = {
    Layout.REALSENSE_ROS1: (".bag",),
    Layout.SDK_BAG: (".bag",),
    Layout.SDK_BAG_249: (".bag",),
    Layout.REALSENSE_ROS2: (".db3", ".mcap", ""),
    Layout.SDK_DB3: (".db3",),
}


def _container(path: Path, layout: Layout) -> str:
    suffix = path.suffix
    allowed = _SUFFIXES[layout]
    if suffix not in allowed:
        names = ", ".join(a or "no extension (rosbag2 folder)" for a in allowed)
        raise OutputError(f"layout {layout} cannot be written to {path.name}: use {names}")
    return suffix


def write_recording(
    path: str | Path,
    *,
    layout: Layout | str,
    frames: Iterable[DepthFrame],
    progress: bool = True,
    force: bool = False,
    T_accel_depth: NDArray[np.float64] | None = None,
) -> int:
    """Write ``frames`` as a recording in ``layout``; return the number of frames written.

    The container follows the extension: ``.bag`` (ROS 1 layouts), ``.db3`` / ``.mcap`` / none
    (a rosbag2 folder) for realsense-ros2, ``.db3`` for sdk-db3. Written under a temporary name
    and renamed when complete. Frames with ``accel_mps2`` get an accelerometer sample each (a
    D435i's: realsense-ros ``<ns>/accel/sample``, SDK bags ``/device_0/sensor_2/Accel_0``; the
    sdk-db3 writer has no motion stream), in the accelerometer frame ``T_accel_depth`` (4, 4)
    (default :func:`accel_extrinsics`), which the recording's extrinsics state.

    Raises:
        OutputError: unknown layout, extension the layout does not allow, existing output.
    """
    if layout not in WRITABLE_LAYOUTS:
        raise OutputError(
            f"cannot write layout {layout!r}; choose one of {', '.join(WRITABLE_LAYOUTS)}"
        )
    layout = Layout(layout)
    path = Path(path)
    suffix = _container(path, layout)
    it = iter(_progress(frames, progress, f"writing {path.name}"))
    T_accel = accel_extrinsics() if T_accel_depth is None else np.asarray(T_accel_depth, float)
    with atomic_output(path, force=force) as tmp:
        if suffix == ".bag":
            with Writer1(tmp) as w1:
                sink = _Sink(w1, MessageBuilder(ros1_store(), ros2=False))
                if layout is Layout.REALSENSE_ROS1:
                    return_n = _write_realsense_ros(sink, it, ROS1_NS, T_accel)
                else:
                    trailing = layout is Layout.SDK_BAG_249
                    return_n = _write_sdk_bag(sink, it, trailing=trailing, T_accel_depth=T_accel)
            return return_n
        plugin = StoragePlugin.MCAP if suffix == ".mcap" else StoragePlugin.SQLITE3
        # rosbags names the storage file after its folder: write the bag as <holder>/<name>,
        # so a rosbag2 folder holds <name>.db3 (not the temporary name), and the holder is a
        # recognisable *.partial leftover if the process is killed
        holder = (
            tmp if suffix == "" else tmp.with_name(tmp.name[: -len(".partial")] + ".bag.partial")
        )
        holder.mkdir()
        folder = holder / path.name
        try:
            with Writer2(folder, version=8, storage_plugin=plugin) as w2:
                sink = _Sink(w2, MessageBuilder(ros2_store(), ros2=True))
                if layout is Layout.REALSENSE_ROS2:
                    return_n = _write_realsense_ros(sink, it, ROS2_NS, T_accel)
                else:
                    return_n = _write_sdk_db3(sink, it)
            if suffix:
                storage = next(folder.glob(f"*{suffix}"))
                storage.rename(tmp)
            else:
                for part in folder.iterdir():
                    part.rename(tmp / part.name)
                folder.rmdir()
        finally:
            if suffix and holder.exists():
                shutil.rmtree(holder, ignore_errors=True)
        return return_n
