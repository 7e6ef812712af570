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
from rosbags.typesys import get_types_from_msg
from rosbags.typesys.store import Typestore

from afford_logs.atomic import atomic_output
from afford_logs.errors import OutputError
from afford_logs.io.layouts import (
    GT_AFFORDANCE_SUFFIX,
    GT_OBJECT_SUFFIX,
    WRITABLE_LAYOUTS,
    Layout,
)
from afford_logs.io.ros import matrix_to_quat, ros1_store, ros2_store
from afford_logs.types import DepthFrame, Intrinsics

ROS1_NS = "/camera"
ROS2_NS = "/camera/camera"
SDK_DEPTH = "/device_0/sensor_0/Depth_0"
SDK_COLOR = "/device_0/sensor_1/Color_0"
SDK_FILE_VERSION = 3

# Message definitions of the vendor types, field for field as realsense-ros and librealsense
# declare them (the real tools store these texts in their bags).
STREAM_INFO_MSG = "uint32 fps\nstring encoding\nbool is_recommended\n"
EXTRINSICS_ROS1_MSG = "std_msgs/Header header\nfloat64[9] rotation\nfloat64[3] translation\n"
EXTRINSICS_ROS2_MSG = "float64[9] rotation\nfloat64[3] translation\n"
TF_MESSAGE_MSG = "geometry_msgs/TransformStamped[] transforms\n"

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


def _register(store: Typestore, msgtype: str, text: str) -> None:
    if msgtype not in store.fielddefs:
        types = get_types_from_msg(text, msgtype)
        types.pop("std_msgs/msg/Header", None)
        store.register(types)


class _Msgs:
    """Build ROS 1 or ROS 2 message objects with one API (Header seq only in ROS 1)."""

    def __init__(self, store: Typestore, *, ros2: bool) -> None:
        self.store = store
        self.ros2 = ros2
        self.t = store.types

    def header(self, stamp_ns: int, frame_id: str, seq: int = 0) -> Any:
        stamp = self.t["builtin_interfaces/msg/Time"](
            sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)
        )
        if self.ros2:
            return self.t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)
        return self.t["std_msgs/msg/Header"](seq=seq, stamp=stamp, frame_id=frame_id)

    def image(
        self, arr: NDArray[Any], encoding: str, stamp_ns: int, frame_id: str, seq: int = 0
    ) -> Any:
        arr = np.ascontiguousarray(arr)
        h, w = arr.shape[:2]
        data = np.frombuffer(
            arr.astype(arr.dtype.newbyteorder("<"), copy=False).tobytes(), np.uint8
        )
        return self.t["sensor_msgs/msg/Image"](
            header=self.header(stamp_ns, frame_id, seq),
            height=h,
            width=w,
            encoding=encoding,
            is_bigendian=0,
            step=arr.nbytes // h,
            data=data,
        )

    def camera_info(
        self, intr: Intrinsics, stamp_ns: int, frame_id: str, *, k_only: bool = False, seq: int = 0
    ) -> Any:
        k = np.array([intr.fx, 0, intr.cx, 0, intr.fy, intr.cy, 0, 0, 1], dtype=np.float64)
        if k_only:  # the SDK fills K only; R and P stay zero
            r, p = np.zeros(9), np.zeros(12)
        else:
            r = np.eye(3).ravel()
            p = np.array([intr.fx, 0, intr.cx, 0, 0, intr.fy, intr.cy, 0, 0, 0, 1, 0], np.float64)
        d = np.array(intr.distortion or (0.0,) * 5, dtype=np.float64)
        roi = self.t["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        names = ("d", "k", "r", "p") if self.ros2 else ("D", "K", "R", "P")
        fields = dict(zip(names, (d, k, r, p), strict=True))
        return self.t["sensor_msgs/msg/CameraInfo"](
            header=self.header(stamp_ns, frame_id, seq),
            height=intr.height,
            width=intr.width,
            distortion_model=intr.distortion_model,
            binning_x=0,
            binning_y=0,
            roi=roi,
            **fields,
        )

    def transform(self, T: NDArray[np.float64]) -> Any:
        x, y, z, w = matrix_to_quat(T[:3, :3])
        return self.t["geometry_msgs/msg/Transform"](
            translation=self.t["geometry_msgs/msg/Vector3"](
                x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])
            ),
            rotation=self.t["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
        )

    def tf_message(self, edges: list[tuple[str, str, NDArray[np.float64]]], stamp_ns: int) -> Any:
        _register(self.store, "tf2_msgs/msg/TFMessage", TF_MESSAGE_MSG)  # not in the Noetic store
        return self.t["tf2_msgs/msg/TFMessage"](
            transforms=[
                self.t["geometry_msgs/msg/TransformStamped"](
                    header=self.header(stamp_ns, parent),
                    child_frame_id=child,
                    transform=self.transform(T),
                )
                for parent, child, T in edges
            ]
        )

    def string(self, text: str) -> Any:
        return self.t["std_msgs/msg/String"](data=text)

    def key_value(self, key: str, value: str) -> Any:
        return self.t["diagnostic_msgs/msg/KeyValue"](key=key, value=value)


class _Sink:
    """One open container: add topics once, write message objects (or raw bytes)."""

    def __init__(self, writer: Writer1 | Writer2, store: Typestore, *, ros2: bool) -> None:
        self.writer = writer
        self.store = store
        self.ros2 = ros2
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
        raw = self.serialize(msg, msgtype)
        self.write_raw(topic, msgtype, t_ns, raw, latched=latched)

    def serialize(self, msg: Any, msgtype: str) -> bytes:
        if self.ros2:
            return bytes(self.store.serialize_cdr(msg, msgtype))
        return bytes(self.store.serialize_ros1(msg, msgtype))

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


def _progress(frames: Iterable[DepthFrame], progress: bool, desc: str) -> Iterator[DepthFrame]:
    if not progress:
        yield from frames
        return
    from tqdm import tqdm

    total = len(frames) if isinstance(frames, Sized) else None
    yield from tqdm(frames, total=total, desc=desc, unit="frame", file=sys.stderr, leave=False)


# ---------------------------------------------------------------- realsense-ros


def _write_realsense_ros(sink: _Sink, m: _Msgs, frames: Iterator[DepthFrame], ns: str) -> int:
    first = next(frames, None)
    if first is None:
        raise OutputError("no frames to write")
    depth_frame = first.frame_id or "camera_depth_optical_frame"
    color_frame = first.color_frame_id or "camera_color_optical_frame"
    t0 = first.log_time_ns
    if first.color is not None and first.T_color_depth is not None:
        T = np.asarray(first.T_color_depth, dtype=np.float64)
        ext_type = (
            "realsense2_camera_msgs/msg/Extrinsics"
            if m.ros2
            else "realsense2_camera/msg/Extrinsics"
        )
        _register(m.store, ext_type, EXTRINSICS_ROS2_MSG if m.ros2 else EXTRINSICS_ROS1_MSG)
        fields = {"rotation": T[:3, :3].T.ravel().copy(), "translation": T[:3, 3].copy()}
        if not m.ros2:
            fields["header"] = m.header(first.stamp_ns, depth_frame)
        ext = m.t[ext_type](**fields)
        sink.write(f"{ns}/extrinsics/depth_to_color", ext_type, t0, ext, latched=True)
        # tf: the pose of the colour optical frame in the depth optical frame
        tf = m.tf_message([(depth_frame, color_frame, _pose_inv(T))], first.stamp_ns)
        sink.write("/tf_static", "tf2_msgs/msg/TFMessage", t0, tf, latched=True)
    n = 0
    for f in chain([first], frames):
        t, stamp, seq = f.log_time_ns, f.stamp_ns, f.index
        fid = f.frame_id or depth_frame
        depth = _depth_raw(f.depth_m, 0.001)  # realsense-ros depth is always mm
        sink.write(
            f"{ns}/depth/image_rect_raw",
            "sensor_msgs/msg/Image",
            t,
            m.image(depth, "16UC1", stamp, fid, seq),
        )
        sink.write(
            f"{ns}/depth/camera_info",
            "sensor_msgs/msg/CameraInfo",
            t,
            m.camera_info(f.intrinsics, stamp, fid, seq=seq),
        )
        if f.color is not None and f.color_intrinsics is not None:
            cfid = f.color_frame_id or color_frame
            sink.write(
                f"{ns}/color/image_raw",
                "sensor_msgs/msg/Image",
                t,
                m.image(f.color, "rgb8", stamp, cfid, seq),
            )
            sink.write(
                f"{ns}/color/camera_info",
                "sensor_msgs/msg/CameraInfo",
                t,
                m.camera_info(f.color_intrinsics, stamp, cfid, seq=seq),
            )
        _write_gt(sink, m, f, ns, fid)
        n += 1
    return n


def _write_gt(sink: _Sink, m: _Msgs, f: DepthFrame, ns: str, frame_id: str) -> None:
    if f.ground_truth is None:
        return
    gt = f.ground_truth
    sink.write(
        ns + GT_OBJECT_SUFFIX,
        "sensor_msgs/msg/Image",
        f.log_time_ns,
        m.image(gt.object_ids.astype(np.uint16), "mono16", f.stamp_ns, frame_id, f.index),
    )
    sink.write(
        ns + GT_AFFORDANCE_SUFFIX,
        "sensor_msgs/msg/Image",
        f.log_time_ns,
        m.image(gt.affordance_ids.astype(np.uint8), "mono8", f.stamp_ns, frame_id, f.index),
    )


# ---------------------------------------------------------------- RealSense SDK


_DEVICE_INFO = {
    "Name": "Intel RealSense D435",
    "Serial Number": "000000000000",
    "Firmware Version": "05.09.14.00",
    "Product Id": "0B07",
    "Library Version": "2.50.0",
}


def _sdk_units(f: DepthFrame) -> float:
    return float(f.depth_scale) if f.depth_scale and f.depth_scale > 0 else 0.001


def _write_sdk_bag(sink: _Sink, m: _Msgs, frames: Iterator[DepthFrame], *, trailing: bool) -> int:
    first = next(frames, None)
    if first is None:
        raise OutputError("no frames to write")
    _register(m.store, "realsense_msgs/msg/StreamInfo", STREAM_INFO_MSG)
    t0 = 0
    units = _sdk_units(first)
    info = dict(_DEVICE_INFO, **({} if trailing else {"Library Version": "2.48.0"}))
    sink.write(
        "/file_version",
        "std_msgs/msg/UInt32",
        t0,
        m.t["std_msgs/msg/UInt32"](data=SDK_FILE_VERSION),
    )
    for key, value in info.items():
        sink.write("/device_0/info", "diagnostic_msgs/msg/KeyValue", t0, m.key_value(key, value))
    sink.write(
        "/device_0/sensor_0/info",
        "diagnostic_msgs/msg/KeyValue",
        t0,
        m.key_value("Name", "Stereo Module"),
    )
    sink.write(
        f"{SDK_DEPTH}/info",
        "realsense_msgs/msg/StreamInfo",
        t0,
        m.t["realsense_msgs/msg/StreamInfo"](fps=30, encoding="mono16", is_recommended=True),
    )
    sink.write(
        f"{SDK_DEPTH}/info/camera_info",
        "sensor_msgs/msg/CameraInfo",
        t0,
        m.camera_info(_sdk_model(first.intrinsics), 0, "", k_only=True),
    )
    option = "/device_0/sensor_0/option/Depth Units"
    sink.write(
        f"{option}/value", "std_msgs/msg/Float32", t0, m.t["std_msgs/msg/Float32"](data=units)
    )
    sink.write(
        f"{option}/description",
        "std_msgs/msg/String",
        t0,
        m.string("Number of meters represented by a single depth unit"),
    )
    sink.write(f"{SDK_DEPTH}/tf/0", "geometry_msgs/msg/Transform", t0, m.transform(np.eye(4)))
    color_intr = first.color_intrinsics
    color = first.color is not None and color_intr is not None
    if color and color_intr is not None:
        sink.write(
            "/device_0/sensor_1/info",
            "diagnostic_msgs/msg/KeyValue",
            t0,
            m.key_value("Name", "RGB Camera"),
        )
        sink.write(
            f"{SDK_COLOR}/info",
            "realsense_msgs/msg/StreamInfo",
            t0,
            m.t["realsense_msgs/msg/StreamInfo"](fps=30, encoding="rgb8", is_recommended=True),
        )
        sink.write(
            f"{SDK_COLOR}/info/camera_info",
            "sensor_msgs/msg/CameraInfo",
            t0,
            m.camera_info(_sdk_model(color_intr), 0, "", k_only=True),
        )
        T = first.T_color_depth if first.T_color_depth is not None else np.eye(4)
        # librealsense stores the extrinsics reference (depth) -> stream (colour)
        sink.write(
            f"{SDK_COLOR}/tf/0", "geometry_msgs/msg/Transform", t0, m.transform(np.asarray(T))
        )
    n = 0
    for f in chain([first], frames):
        t = f.log_time_ns
        scale = _sdk_units(f)
        depth = m.image(_depth_raw(f.depth_m, scale), "mono16", f.stamp_ns, "0", f.index)
        raw = sink.serialize(depth, "sensor_msgs/msg/Image")
        if trailing:  # SDK >= 2.49: float32 depth_units after Image.data, definition unchanged
            raw += struct.pack("<f", scale)
        sink.write_raw(f"{SDK_DEPTH}/image/data", "sensor_msgs/msg/Image", t, raw)
        for key, value in (
            ("Frame Counter", str(f.index)),
            ("Time Of Arrival", str(f.stamp_ns // 1_000_000)),
        ):
            sink.write(
                f"{SDK_DEPTH}/image/metadata",
                "diagnostic_msgs/msg/KeyValue",
                t,
                m.key_value(key, value),
            )
        if color and f.color is not None:
            cimg = m.image(f.color, "rgb8", f.stamp_ns, "0", f.index)
            craw = sink.serialize(cimg, "sensor_msgs/msg/Image")
            if trailing:
                craw += struct.pack("<f", 0.0)
            sink.write_raw(f"{SDK_COLOR}/image/data", "sensor_msgs/msg/Image", t, craw)
        _write_gt(sink, m, f, SDK_DEPTH, "0")
        n += 1
    return n


def _sdk_model(intr: Intrinsics) -> Intrinsics:
    if intr.distortion_model in ("plumb_bob", "") and not any(intr.distortion):
        # what the SDK calls an undistorted (rectified) stream
        return Intrinsics(
            intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy, "Brown Conrady", (0.0,) * 5
        )
    return intr


def _sdk_camera_info_string(intr: Intrinsics) -> str:
    coeffs = ",".join(repr(float(c)) for c in (intr.distortion or (0.0,) * 5))
    model = "Brown Conrady" if intr.distortion_model in ("plumb_bob", "") else intr.distortion_model
    return (
        f"width={intr.width};height={intr.height};fx={intr.fx!r};ppx={intr.cx!r};"
        f"fy={intr.fy!r};ppy={intr.cy!r};model={model};coeffs={coeffs}"
    )


def _sdk_extrinsics_string(T: NDArray[np.float64]) -> str:
    rot = ",".join(f"{v:.6f}" for v in np.asarray(T)[:3, :3].T.ravel())  # column-major
    trans = ",".join(f"{v:.6f}" for v in np.asarray(T)[:3, 3])
    return f"rotation={rot};translation={trans}"


def _write_sdk_db3(sink: _Sink, m: _Msgs, frames: Iterator[DepthFrame]) -> int:
    first = next(frames, None)
    if first is None:
        raise OutputError("no frames to write")
    t0 = 0
    units = _sdk_units(first)
    S = "std_msgs/msg/String"
    sink.write(
        "/file_version",
        "std_msgs/msg/UInt32",
        t0,
        m.t["std_msgs/msg/UInt32"](data=SDK_FILE_VERSION),
    )
    info = dict(_DEVICE_INFO, **{"Library Version": "2.58.0"})
    sink.write("/device_0/info", S, t0, m.string(";".join(f"{k}={v}" for k, v in info.items())))
    sink.write("/device_0/sensor_0/info", S, t0, m.string("Name=Stereo Module"))
    sink.write(f"{SDK_DEPTH}/info", S, t0, m.string("encoding=Z16;fps=30"))
    sink.write(
        f"{SDK_DEPTH}/info/camera_info", S, t0, m.string(_sdk_camera_info_string(first.intrinsics))
    )
    option = "/device_0/sensor_0/option/Depth_Units"
    sink.write(f"{option}/value", S, t0, m.string(f"{units:.6f}"))
    sink.write(
        f"{option}/description",
        S,
        t0,
        m.string("Number of meters represented by a single depth unit"),
    )
    sink.write(f"{SDK_DEPTH}/tf/0", S, t0, m.string(_sdk_extrinsics_string(np.eye(4))))
    edges = [("ref_0", "Depth_0", np.eye(4))]
    color = first.color is not None and first.color_intrinsics is not None
    if color:
        assert first.color_intrinsics is not None
        sink.write("/device_0/sensor_1/info", S, t0, m.string("Name=RGB Camera"))
        sink.write(f"{SDK_COLOR}/info", S, t0, m.string("encoding=RGB8;fps=30"))
        sink.write(
            f"{SDK_COLOR}/info/camera_info",
            S,
            t0,
            m.string(_sdk_camera_info_string(first.color_intrinsics)),
        )
        T = np.asarray(first.T_color_depth if first.T_color_depth is not None else np.eye(4))
        sink.write(f"{SDK_COLOR}/tf/0", S, t0, m.string(_sdk_extrinsics_string(T)))
        edges.append(("ref_0", "Color_0", _pose_inv(T)))
    sink.write("/tf_static", "tf2_msgs/msg/TFMessage", t0, m.tf_message(edges, 0), latched=True)
    n = 0
    for f in chain([first], frames):
        t = f.log_time_ns
        scale = _sdk_units(f)
        sink.write(
            f"{SDK_DEPTH}/image/data",
            "sensor_msgs/msg/Image",
            t,
            m.image(_depth_raw(f.depth_m, scale), "mono16", f.stamp_ns, "Depth_0"),
        )
        meta = f"Frame Counter={f.index};Time Of Arrival={f.stamp_ns // 1_000_000};Depth Units={scale:.6f};"
        sink.write(f"{SDK_DEPTH}/image/metadata", S, t, m.string(meta))
        if color and f.color is not None:
            sink.write(
                f"{SDK_COLOR}/image/data",
                "sensor_msgs/msg/Image",
                t,
                m.image(f.color, "rgb8", f.stamp_ns, "Color_0"),
            )
        _write_gt(sink, m, f, SDK_DEPTH, "Depth_0")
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
) -> int:
    """Write ``frames`` as a recording in ``layout``; return the number of frames written.

    The container follows the extension: ``.bag`` (ROS 1 layouts), ``.db3`` / ``.mcap`` / none
    (a rosbag2 folder) for realsense-ros2, ``.db3`` for sdk-db3. Written under a temporary name
    and renamed when complete.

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
    with atomic_output(path, force=force) as tmp:
        if suffix == ".bag":
            store = ros1_store()
            m = _Msgs(store, ros2=False)
            with Writer1(tmp) as w1:
                sink = _Sink(w1, store, ros2=False)
                if layout is Layout.REALSENSE_ROS1:
                    return_n = _write_realsense_ros(sink, m, it, ROS1_NS)
                else:
                    return_n = _write_sdk_bag(sink, m, it, trailing=layout is Layout.SDK_BAG_249)
            return return_n
        store = ros2_store()
        m = _Msgs(store, ros2=True)
        plugin = StoragePlugin.MCAP if suffix == ".mcap" else StoragePlugin.SQLITE3
        folder = tmp if suffix == "" else tmp.with_name(tmp.name + ".rosbag2")
        try:
            with Writer2(folder, version=8, storage_plugin=plugin) as w2:
                sink = _Sink(w2, store, ros2=True)
                if layout is Layout.REALSENSE_ROS2:
                    return_n = _write_realsense_ros(sink, m, it, ROS2_NS)
                else:
                    return_n = _write_sdk_db3(sink, m, it)
            if suffix:
                storage = next(folder.glob(f"*{suffix}"))
                storage.rename(tmp)
        finally:
            if suffix and folder.exists():
                shutil.rmtree(folder, ignore_errors=True)
        return return_n
