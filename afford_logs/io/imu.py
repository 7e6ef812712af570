"""A recording's accelerometer: where its axes point, and its reading around a depth frame.

A D435i has an accelerometer (realsense-ros ``<ns>/accel/sample`` or, with
``unite_imu_method``, ``<ns>/imu``; SDK recordings ``/device_N/sensor_N/Accel_N/imu/data``),
all ``sensor_msgs/Imu``. At rest it reads the reaction to gravity: a vector pointing up, which
the object frame takes as "up" when no support plane is found. Its axes are turned into the
depth optical frame with the recording's extrinsics (:func:`accel_rotation`); each depth frame
gets the mean of the samples near it (:class:`AccelSamples`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.io.camera import extrinsics_from_sdk_string, matrix_from_rs_extrinsics
from afford_logs.io.layouts import StreamSpec
from afford_logs.io.ros_msgs import transform_matrix

#: accelerometer samples within this of a depth frame (log time) are averaged for it: a
#: robot's camera accelerates for moments, gravity stays, and a D435i gives 63-250 samples/s
ACCEL_WINDOW_NS = 100_000_000


def sdk_pose(msg: Any) -> NDArray[np.float64] | None:
    """The 4x4 of an SDK ``tf/0`` message: a Transform (bag) or a key=value string (db3)."""
    if msg is None:
        return None
    if hasattr(msg, "data"):
        return extrinsics_from_sdk_string(msg.data)
    return transform_matrix(msg.translation, msg.rotation)


def accel_rotation(
    spec: StreamSpec,
    first: Callable[[str | None], Any],
    tf_lookup: Callable[..., NDArray[np.float64] | None],
    *,
    sdk: bool,
) -> NDArray[np.float64] | None:
    """Return ``R_depth_accel`` (3, 3): the accelerometer's axes -> the depth optical frame.

    None when ``spec`` has no accelerometer stream.
    ``first(topic)`` decodes a topic's first message, ``tf_lookup(target=, source=)`` walks the
    recording's ``/tf_static``. SDK: the motion stream's pose to the device reference (like
    colour's); realsense-ros: ``extrinsics/depth_to_accel``, else ``/tf_static`` from the depth
    image's frame to the Imu header's; the identity when the recording says nothing (on a
    D435i the two are aligned to a fraction of a degree).
    """
    if not spec.accel_topic:
        return None
    if spec.R_depth_accel is not None:
        return np.asarray(spec.R_depth_accel, np.float64).reshape(3, 3)
    T_accel_depth = None
    if spec.accel_tf_topic:
        T_accel_ref = sdk_pose(first(spec.accel_tf_topic))
        T_depth_ref = sdk_pose(first(spec.depth_tf_topic))
        if T_accel_ref is not None:
            T_ref = T_depth_ref if T_depth_ref is not None else np.eye(4)
            T_accel_depth = T_accel_ref @ np.linalg.inv(T_ref)
    elif spec.accel_extrinsics_topic:
        ext = first(spec.accel_extrinsics_topic)
        if ext is not None:
            T_accel_depth = matrix_from_rs_extrinsics(ext.rotation, ext.translation)
    if T_accel_depth is None and not sdk:
        depth, imu = first(spec.depth_topic), first(spec.accel_topic)
        if depth is not None and imu is not None and depth.header.frame_id:
            T_accel_depth = tf_lookup(target=imu.header.frame_id, source=depth.header.frame_id)
    if T_accel_depth is None:
        return np.eye(3)
    return np.asarray(T_accel_depth[:3, :3].T, np.float64)


class AccelSamples:
    """The recent samples ``(log time, reading (3,))`` of each accelerometer topic."""

    def __init__(self, topics: Iterable[str | None]) -> None:
        self.topics = {t for t in topics if t}
        self._samples: dict[str, deque[tuple[int, NDArray[np.float64]]]] = {
            t: deque(maxlen=512) for t in self.topics
        }

    def add(self, topic: str, t_ns: int, msg: Any) -> None:
        """Keep one decoded ``sensor_msgs/Imu`` of ``topic`` logged at ``t_ns``."""
        a = msg.linear_acceleration
        self._samples[topic].append((t_ns, np.array([a.x, a.y, a.z], np.float64)))

    def mean(
        self, topic: str | None, t_ns: int, R_depth_accel: NDArray[np.float64] | None
    ) -> NDArray[np.float64] | None:
        """Mean (3,) of ``topic``'s samples within :data:`ACCEL_WINDOW_NS` of ``t_ns``, in the
        depth optical frame; the nearest sample when none is that near (up to 5 windows away);
        None without one."""
        samples = self._samples.get(topic or "")
        if not samples:
            return None
        times = np.array([s[0] for s in samples], np.int64)
        dt = np.abs(times - t_ns)
        near = dt <= ACCEL_WINDOW_NS
        if not near.any():
            if dt.min() > 5 * ACCEL_WINDOW_NS:
                return None
            near = dt == dt.min()
        values = np.array([s[1] for s in samples], np.float64)  # (S, 3)
        R = np.eye(3) if R_depth_accel is None else R_depth_accel
        return np.asarray(R @ values[near].mean(axis=0), np.float64)
