"""ROS message builders and readers, for both type stores (ROS 1 Noetic and ROS 2 Humble).

Every writer of afford-logs (recordings in :mod:`afford_logs.io.writers`, MCAP in
:mod:`afford_logs.io.mcap_out`) builds its stamps, headers, images, CameraInfo and tf messages
here, and every reader (:mod:`afford_logs.io.bags`, :mod:`afford_logs.io.mcap_in`, the viewer)
turns them back into nanoseconds, :class:`Intrinsics` and 4x4 poses here. rosbags does the
(de)serialisation; the objects read may come from rosbags or from mcap_ros2 (same field names).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.errors import RecordingError
from afford_logs.io.ros import register_msgdef, shared_ros2_store
from afford_logs.types import Intrinsics

if TYPE_CHECKING:
    from afford_logs.io.rosbags_shim import Typestore

NS_PER_S = 1_000_000_000
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
IMAGE = "sensor_msgs/msg/Image"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
# tf2_msgs/TFMessage is not in rosbags' Noetic store; realsense-ros bags declare it like this
TF_MESSAGE_MSG = "geometry_msgs/TransformStamped[] transforms\n"

#: a (parent frame, child frame, T_parent_child) edge of the tf tree
TfEdge = tuple[str, str, NDArray[np.float64]]


# ---------------------------------------------------------------- stamps


def split_ns(t_ns: int) -> tuple[int, int]:
    """Return ``(sec, nanosec)`` of a time in nanoseconds, as ``builtin_interfaces/Time`` holds it."""
    sec, nanosec = divmod(int(t_ns), NS_PER_S)
    return sec, nanosec


def join_ns(sec: int, nanosec: int) -> int:
    """Return the nanoseconds of a ``builtin_interfaces/Time`` (``sec``, ``nanosec``)."""
    return int(sec) * NS_PER_S + int(nanosec)


def header_stamp_ns(header: Any) -> int:
    """Return the stamp of a ROS 1 or ROS 2 header in nanoseconds."""
    return join_ns(header.stamp.sec, header.stamp.nanosec)


# ---------------------------------------------------------------- builders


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


class MessageBuilder:
    """Build rosbags message objects of one type store with one API for ROS 1 and ROS 2.

    ROS 1 headers carry ``seq`` and its CameraInfo spells ``D K R P`` upper case; ROS 2 has no
    ``seq`` and spells ``d k r p``. :meth:`serialize` gives ROS 1 bytes or ROS 2 CDR to match.
    """

    def __init__(self, store: Typestore, *, ros2: bool) -> None:
        self.store = store
        self.ros2 = ros2
        self.types = store.types

    def serialize(self, msg: Any, msgtype: str) -> bytes:
        """Return the serialised bytes of ``msg`` (ROS 2: little-endian CDR; ROS 1: ROS 1)."""
        if self.ros2:
            return bytes(self.store.serialize_cdr(msg, msgtype))
        return bytes(self.store.serialize_ros1(msg, msgtype))

    def time(self, t_ns: int) -> Any:
        """Return a ``builtin_interfaces/Time`` of ``t_ns``."""
        sec, nanosec = split_ns(t_ns)
        return self.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)

    def header(self, *, stamp_ns: int, frame_id: str, seq: int = 0) -> Any:
        """Return a ``std_msgs/Header`` (``seq`` only in ROS 1)."""
        extra = {} if self.ros2 else {"seq": seq}
        return self.types["std_msgs/msg/Header"](
            stamp=self.time(stamp_ns), frame_id=frame_id, **extra
        )

    def image_msg(self, img: ImageMsg) -> Any:
        """Return a ``sensor_msgs/Image`` with the fields of ``img`` (``seq`` only in ROS 1)."""
        return self.types[IMAGE](
            header=self.header(stamp_ns=img.stamp_ns, frame_id=img.frame_id, seq=img.seq),
            height=img.height,
            width=img.width,
            encoding=img.encoding,
            is_bigendian=int(img.is_bigendian),
            step=img.step,
            data=img.data,
        )

    def image(
        self, array: NDArray[Any], *, encoding: str, stamp_ns: int, frame_id: str, seq: int = 0
    ) -> Any:
        """Return a ``sensor_msgs/Image`` of an (H, W) or (H, W, C) array (little endian)."""
        arr = np.ascontiguousarray(array)
        h, w = arr.shape[:2]
        little = arr.astype(arr.dtype.newbyteorder("<"), copy=False)
        img = ImageMsg(
            stamp_ns=stamp_ns,
            frame_id=frame_id,
            height=h,
            width=w,
            encoding=encoding,
            is_bigendian=False,
            step=arr.nbytes // h if h else 0,
            data=np.frombuffer(little.tobytes(), np.uint8),
            seq=seq,
        )
        return self.image_msg(img)

    def camera_info(
        self,
        intr: Intrinsics,
        *,
        stamp_ns: int,
        frame_id: str,
        k_only: bool = False,
        seq: int = 0,
    ) -> Any:
        """Return a ``sensor_msgs/CameraInfo``: K from ``intr``, R identity, P = [K | 0].

        ``k_only``: R and P left zero, as the RealSense SDK writes them.
        """
        k = np.array([intr.fx, 0, intr.cx, 0, intr.fy, intr.cy, 0, 0, 1], dtype=np.float64)
        if k_only:
            r, p = np.zeros(9), np.zeros(12)
        else:
            r = np.eye(3).ravel()
            p = np.array([intr.fx, 0, intr.cx, 0, 0, intr.fy, intr.cy, 0, 0, 0, 1, 0], np.float64)
        d = np.array(intr.distortion, dtype=np.float64)
        names = ("d", "k", "r", "p") if self.ros2 else ("D", "K", "R", "P")
        roi = self.types["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        return self.types[CAMERA_INFO](
            header=self.header(stamp_ns=stamp_ns, frame_id=frame_id, seq=seq),
            height=intr.height,
            width=intr.width,
            distortion_model=intr.distortion_model,
            binning_x=0,
            binning_y=0,
            roi=roi,
            **dict(zip(names, (d, k, r, p), strict=True)),
        )

    def transform(self, T: NDArray[np.float64]) -> Any:
        """Return a ``geometry_msgs/Transform`` of a 4x4 pose."""
        T = np.asarray(T, dtype=np.float64)
        x, y, z, w = matrix_to_quat(T[:3, :3])
        t = self.types
        return t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](
                x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])
            ),
            rotation=t["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
        )

    def tf_message(self, edges: Iterable[TfEdge], *, stamp_ns: int) -> Any:
        """Return a ``tf2_msgs/TFMessage`` of ``(parent, child, T_parent_child)`` edges."""
        register_msgdef(self.store, TF_MESSAGE, TF_MESSAGE_MSG)  # ROS 1: not in the store
        return self.types[TF_MESSAGE](
            transforms=[
                self.types["geometry_msgs/msg/TransformStamped"](
                    header=self.header(stamp_ns=stamp_ns, frame_id=parent),
                    child_frame_id=child,
                    transform=self.transform(T),
                )
                for parent, child, T in edges
            ]
        )

    def imu(self, accel: NDArray[np.float64], *, stamp_ns: int, frame_id: str, seq: int = 0) -> Any:
        """Return a ``sensor_msgs/Imu`` with ``linear_acceleration`` (3,) m/s^2 only.

        Orientation and angular velocity unknown (covariance[0] = -1), as realsense-ros writes
        its ``accel/sample`` stream.
        """
        t = self.types
        unknown = np.zeros(9)
        unknown[0] = -1.0
        a = np.asarray(accel, np.float64)
        return t["sensor_msgs/msg/Imu"](
            header=self.header(stamp_ns=stamp_ns, frame_id=frame_id, seq=seq),
            orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=unknown,
            angular_velocity=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            angular_velocity_covariance=unknown.copy(),
            linear_acceleration=t["geometry_msgs/msg/Vector3"](
                x=float(a[0]), y=float(a[1]), z=float(a[2])
            ),
            linear_acceleration_covariance=np.zeros(9),
        )

    def string(self, text: str) -> Any:
        """Return a ``std_msgs/String``."""
        return self.types["std_msgs/msg/String"](data=text)

    def key_value(self, key: str, value: str) -> Any:
        """Return a ``diagnostic_msgs/KeyValue``."""
        return self.types["diagnostic_msgs/msg/KeyValue"](key=key, value=value)


@cache
def ros2() -> MessageBuilder:
    """Return the builder of the process-wide ROS 2 store (standard types only)."""
    return MessageBuilder(shared_ros2_store(), ros2=True)


def encode_image(array: NDArray[Any], *, encoding: str, frame_id: str, stamp_ns: int) -> bytes:
    """Return the ROS 2 CDR of a ``sensor_msgs/msg/Image`` holding ``array`` (H, W[, C])."""
    msg = ros2().image(array, encoding=encoding, stamp_ns=stamp_ns, frame_id=frame_id)
    return ros2().serialize(msg, IMAGE)


def encode_parsed_image(img: ImageMsg) -> bytes:
    """Return the ROS 2 CDR of an Image parsed by :func:`afford_logs.io.ros.parse_ros1_image`."""
    return ros2().serialize(ros2().image_msg(img), IMAGE)


def encode_camera_info(intr: Intrinsics, *, frame_id: str, stamp_ns: int) -> bytes:
    """Return the ROS 2 CDR of a ``sensor_msgs/msg/CameraInfo`` with k, r, p filled."""
    return ros2().serialize(
        ros2().camera_info(intr, stamp_ns=stamp_ns, frame_id=frame_id), CAMERA_INFO
    )


def encode_tf_message(edges: Iterable[TfEdge], *, stamp_ns: int) -> bytes:
    """Return the ROS 2 CDR of a ``tf2_msgs/msg/TFMessage`` of (parent, child, T_parent_child)."""
    return ros2().serialize(ros2().tf_message(edges, stamp_ns=stamp_ns), TF_MESSAGE)


def fill_camera_info_projection(cdr: bytes) -> bytes:
    """Fill P from K (and R with identity) in a ROS 2 CameraInfo that left them zero.

    The RealSense SDK fills K only; viewers project with P. Raises RecordingError when the
    message does not decode (a damaged recording).
    """
    store = shared_ros2_store()
    try:
        msg: Any = store.deserialize_cdr(cdr, CAMERA_INFO)
    except Exception as err:  # rosbags' SerdeError, or a string that is not UTF-8
        raise RecordingError(
            f"a CameraInfo message cannot be decoded ({' '.join(str(err).split())[:200]})"
        ) from err
    k = np.asarray(msg.k, dtype=np.float64)
    if np.any(np.asarray(msg.p)) or not k.any():
        return cdr
    msg.p = np.array([k[0], k[1], k[2], 0, k[3], k[4], k[5], 0, 0, 0, 1, 0], dtype=np.float64)
    if not np.any(np.asarray(msg.r)):
        msg.r = np.eye(3).ravel()
    return bytes(store.serialize_cdr(msg, CAMERA_INFO))


# ---------------------------------------------------------------- readers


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


def intrinsics_from_camera_info(msg: Any) -> Intrinsics | None:
    """Return intrinsics from a ROS 1 (``K``, ``P``) or ROS 2 (``k``, ``p``) CameraInfo.

    K first (the SDK fills only K), P when K is zero; None when neither holds a focal length.
    """
    ros2_names = hasattr(msg, "k")
    k = np.asarray(msg.k if ros2_names else msg.K, dtype=np.float64)
    p_raw = getattr(msg, "p" if ros2_names else "P", None)
    p = np.asarray(p_raw if p_raw is not None else np.zeros(12), dtype=np.float64)
    d = getattr(msg, "d" if ros2_names else "D", ())
    if k.size == 9 and k[0] > 0 and k[4] > 0:
        fx, fy, cx, cy = k[0], k[4], k[2], k[5]
    elif p.size == 12 and p[0] > 0 and p[5] > 0:
        fx, fy, cx, cy = p[0], p[5], p[2], p[6]
    else:
        return None
    return Intrinsics(
        width=int(msg.width),
        height=int(msg.height),
        fx=float(fx),
        fy=float(fy),
        cx=float(cx),
        cy=float(cy),
        distortion_model=str(msg.distortion_model or "plumb_bob"),
        distortion=tuple(float(x) for x in np.asarray(d, dtype=np.float64)),
    )


def tf_edges(msg: Any) -> list[TfEdge]:
    """Return ``(parent, child, T_parent_child)`` of every transform of a TFMessage."""
    return [
        (
            t.header.frame_id.lstrip("/"),
            t.child_frame_id.lstrip("/"),
            transform_matrix(t.transform.translation, t.transform.rotation),
        )
        for t in msg.transforms
    ]


def lookup_transform(
    edges: Iterable[TfEdge], *, target: str, source: str
) -> NDArray[np.float64] | None:
    """Return ``T_target_source`` (maps points of frame ``source`` into ``target``), or None.

    Composes edges along the tree as tf2 does (realsense-ros publishes camera_link ->
    camera_depth_frame -> camera_depth_optical_frame and the same for colour, not a direct
    edge); each edge may be walked either way. Breadth first from ``target``.
    """
    neighbours: dict[str, dict[str, NDArray[np.float64]]] = {}  # [a][b] = T_a_b
    for parent, child, T in edges:
        neighbours.setdefault(parent, {})[child] = T
        neighbours.setdefault(child, {})[parent] = np.asarray(np.linalg.inv(T), np.float64)
    reached: dict[str, NDArray[np.float64]] = {target: np.eye(4)}  # T_target_x
    queue = deque([target])
    while queue and source not in reached:
        a = queue.popleft()
        for b, T_ab in neighbours.get(a, {}).items():
            if b not in reached:
                reached[b] = reached[a] @ T_ab
                queue.append(b)
    found = reached.get(source)
    return None if found is None else np.asarray(found, dtype=np.float64)
