"""The rosbags names outside its public API, exercised for real: fails when rosbags changes them."""

from __future__ import annotations

import numpy as np

from afford_logs.io.ros import register_msgdef, ros1_store, ros2_store
from afford_logs.io.rosbags_shim import migrate_message, same_wireformat


def _stores_with_a_changed_type():
    """Noetic and Humble stores plus a custom type that lost a field on its way to ROS 2."""
    src, dst = ros1_store(), ros2_store()
    register_msgdef(src, "afford_test/msg/Sample", "float64 x\nuint8 flag\n")
    register_msgdef(dst, "afford_test/msg/Sample", "float64 x\n")
    return src, dst


def test_same_wireformat_tells_byte_compatible_types_from_changed_ones() -> None:
    src, dst = _stores_with_a_changed_type()
    image = "sensor_msgs/msg/Image"  # ROS 1 Header seq is handled by rosbags' ros1_to_cdr
    assert same_wireformat(src=src, dst=dst, src_type=image, dst_type=image)
    sample = "afford_test/msg/Sample"
    assert not same_wireformat(src=src, dst=dst, src_type=sample, dst_type=sample)


def test_migrate_message_follows_the_destination_definition() -> None:
    src, dst = _stores_with_a_changed_type()
    sample = "afford_test/msg/Sample"
    msg = src.types[sample](x=2.5, flag=1)
    new = migrate_message(msg, src=src, dst=dst, src_type=sample, dst_type=sample, cache={})
    back = dst.deserialize_cdr(dst.serialize_cdr(new, sample), sample)
    assert back.x == 2.5 and not hasattr(back, "flag")


def test_migrate_message_drops_seq_and_keeps_the_fields() -> None:
    src, dst = ros1_store(), ros2_store()
    t = src.types
    header = t["std_msgs/msg/Header"](
        seq=9, stamp=t["builtin_interfaces/msg/Time"](sec=3, nanosec=4), frame_id="cam"
    )
    image = t["sensor_msgs/msg/Image"](
        header=header,
        height=1,
        width=2,
        encoding="mono8",
        is_bigendian=0,
        step=2,
        data=np.array([5, 6], np.uint8),
    )
    cache: dict[str, object] = {}
    new = migrate_message(
        image,
        src=src,
        dst=dst,
        src_type="sensor_msgs/msg/Image",
        dst_type="sensor_msgs/msg/Image",
        cache=cache,
    )
    back = dst.deserialize_cdr(
        dst.serialize_cdr(new, "sensor_msgs/msg/Image"), "sensor_msgs/msg/Image"
    )
    assert not hasattr(back.header, "seq")
    assert (back.header.stamp.sec, back.header.stamp.nanosec, back.header.frame_id) == (3, 4, "cam")
    assert back.encoding == "mono8" and list(back.data) == [5, 6]
