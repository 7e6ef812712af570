"""io.ros_msgs and io.pointcloud2: builders and readers, both type stores, both decoders."""

from __future__ import annotations

import numpy as np
import pytest
from mcap_ros2.decoder import DecoderFactory

from afford_logs.errors import RecordingError
from afford_logs.io.pointcloud2 import (
    cloud_array_from_msg,
    cloud_array_from_points,
    decode_pointcloud2,
    encode_pointcloud2,
)
from afford_logs.io.ros import ros1_store, ros2_msgdef, ros2_store
from afford_logs.io.ros_msgs import (
    MessageBuilder,
    header_stamp_ns,
    intrinsics_from_camera_info,
    join_ns,
    lookup_transform,
    split_ns,
    tf_edges,
    transform_matrix,
)
from afford_logs.types import Intrinsics

INTR = Intrinsics(64, 48, 60.5, 61.0, 31.2, 23.9, "plumb_bob", (0.1, -0.02, 0.0, 0.0, 0.001))


def _mcap_ros2_decode(msgtype: str, cdr: bytes) -> object:
    """Decode CDR the way the viewer does: mcap_ros2 with the ros2msg schema text."""
    from types import SimpleNamespace

    schema = SimpleNamespace(
        id=1, name=msgtype, encoding="ros2msg", data=ros2_msgdef(ros2_store(), msgtype).encode()
    )
    decoder = DecoderFactory().decoder_for("cdr", schema)
    assert decoder is not None
    return decoder(cdr)


@pytest.mark.parametrize("t_ns", [0, 1, 999_999_999, 1_700_000_000_123_456_789])
def test_stamps_split_and_join(t_ns: int) -> None:
    sec, nanosec = split_ns(t_ns)
    assert 0 <= nanosec < 1_000_000_000 and join_ns(sec, nanosec) == t_ns


@pytest.mark.parametrize("ros2", [False, True])
def test_camera_info_round_trip_in_both_stores(ros2: bool) -> None:
    m = MessageBuilder(ros2_store() if ros2 else ros1_store(), ros2=ros2)
    msg = m.camera_info(INTR, stamp_ns=1_700_000_000_000_000_042, frame_id="cam", seq=7)
    raw = m.serialize(msg, "sensor_msgs/msg/CameraInfo")
    back = (
        m.store.deserialize_cdr(raw, "sensor_msgs/msg/CameraInfo")
        if ros2
        else m.store.deserialize_ros1(raw, "sensor_msgs/msg/CameraInfo")
    )
    assert header_stamp_ns(back.header) == 1_700_000_000_000_000_042
    assert ros2 or back.header.seq == 7  # ROS 1 headers carry seq, ROS 2 ones do not
    assert vars(intrinsics_from_camera_info(back)) == vars(INTR)
    # the SDK fills K only: still read from K
    k_only = m.camera_info(INTR, stamp_ns=0, frame_id="", k_only=True)
    assert not np.any(k_only.p if ros2 else k_only.P)
    assert intrinsics_from_camera_info(k_only).fx == INTR.fx


def test_one_camera_info_reader_for_rosbags_and_mcap_ros2_objects() -> None:
    m = MessageBuilder(ros2_store(), ros2=True)
    cdr = m.serialize(m.camera_info(INTR, stamp_ns=5, frame_id="c"), "sensor_msgs/msg/CameraInfo")
    decoded = _mcap_ros2_decode("sensor_msgs/msg/CameraInfo", cdr)
    assert vars(intrinsics_from_camera_info(decoded)) == vars(INTR)
    zero = m.camera_info(Intrinsics(4, 4, 0.0, 0.0, 0.0, 0.0), stamp_ns=0, frame_id="")
    assert intrinsics_from_camera_info(zero) is None  # no focal length anywhere


def test_lookup_transform_walks_the_tree_both_ways(scene) -> None:
    a_b, b_c, a_d = scene.pose(10, (1, 0, 0)), scene.pose(-30, (0, 2, 0)), scene.pose(45, (0, 0, 3))
    edges = [("a", "b", a_b), ("b", "c", b_c), ("a", "d", a_d)]
    np.testing.assert_allclose(lookup_transform(edges, target="a", source="c"), a_b @ b_c)
    np.testing.assert_allclose(
        lookup_transform(edges, target="c", source="d"), np.linalg.inv(a_b @ b_c) @ a_d
    )
    np.testing.assert_array_equal(lookup_transform(edges, target="c", source="c"), np.eye(4))
    assert lookup_transform(edges, target="a", source="elsewhere") is None


def test_tf_message_round_trip_through_mcap_ros2(scene) -> None:
    m = MessageBuilder(ros2_store(), ros2=True)
    T = scene.pose(33, (0.015, 0.0003, -0.2))
    cdr = m.serialize(m.tf_message([("/depth", "color", T)], stamp_ns=0), "tf2_msgs/msg/TFMessage")
    [(parent, child, back)] = tf_edges(_mcap_ros2_decode("tf2_msgs/msg/TFMessage", cdr))
    assert (parent, child) == ("depth", "color")  # a leading slash is not part of the name
    np.testing.assert_allclose(back, T, atol=1e-12)
    t = m.transform(T)
    np.testing.assert_allclose(transform_matrix(t.translation, t.rotation), T, atol=1e-12)


def test_pointcloud2_round_trip_with_fields_and_rgb() -> None:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(50, 3)).astype(np.float32)
    fields = {"object_id": np.arange(50, dtype=np.uint16), "score": rng.random(50, np.float32)}
    rgb = rng.integers(0, 256, size=(50, 3), dtype=np.uint8)
    cdr = encode_pointcloud2(points=pts, fields=fields, frame_id="cam", stamp_ns=12, rgb=rgb)
    arr, frame_id, stamp = decode_pointcloud2(cdr)
    assert (frame_id, stamp, arr.dtype.names) == (
        "cam",
        12,
        ("x", "y", "z", "object_id", "score", "rgb"),
    )
    np.testing.assert_array_equal(arr, cloud_array_from_points(pts, fields=fields, rgb=rgb))
    decoded = cloud_array_from_msg(_mcap_ros2_decode("sensor_msgs/msg/PointCloud2", cdr))
    np.testing.assert_array_equal(decoded, arr)


def test_pointcloud2_rows_padded_and_truncated() -> None:
    m = MessageBuilder(ros2_store(), ros2=True)
    t = m.types
    cloud = cloud_array_from_points(np.arange(12, dtype=np.float32).reshape(4, 3))
    rows = np.zeros((2, 2 * 12 + 4), np.uint8)  # 2 x 2 points, 4 padding bytes per row
    rows[:, :24] = np.frombuffer(cloud.tobytes(), np.uint8).reshape(2, 24)
    fields = [
        t["sensor_msgs/msg/PointField"](name=n, offset=4 * i, datatype=7, count=1)
        for i, n in enumerate("xyz")
    ]
    msg = t["sensor_msgs/msg/PointCloud2"](
        header=m.header(stamp_ns=0, frame_id=""),
        height=2,
        width=2,
        fields=fields,
        is_bigendian=False,
        point_step=12,
        row_step=28,
        data=rows.ravel(),
        is_dense=True,
    )
    np.testing.assert_array_equal(cloud_array_from_msg(msg)["z"], cloud["z"])
    msg.data = rows.ravel()[:20]
    with pytest.raises(RecordingError, match="on /pts: 20 data bytes, 4 points"):
        cloud_array_from_msg(msg, topic="/pts")
