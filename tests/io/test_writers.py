"""write_recording -> open_recording round trips for every layout and container."""

from __future__ import annotations

import struct

import click
import numpy as np
import pytest
from click.testing import CliRunner
from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag2 import Reader as Reader2
from rosbags.typesys import Stores, get_typestore

from afford_logs.errors import LayoutError, OutputError, RecordingError
from afford_logs.io.bags import open_recording
from afford_logs.io.layouts import WRITABLE_LAYOUTS, Layout, is_depth_units_topic
from afford_logs.io.writers import write_recording

CASES = [
    ("realsense-ros1", "rec.bag"),
    ("realsense-ros2", "rec.db3"),
    ("realsense-ros2", "rec.mcap"),
    ("realsense-ros2", "rec"),
    ("sdk-bag", "rec.bag"),
    ("sdk-bag-249", "rec.bag"),
    ("sdk-db3", "rec.db3"),
]


@pytest.mark.parametrize(("layout", "name"), CASES)
def test_round_trip(tmp_path, scene, layout, name):
    frames = scene.make_frames(3)
    path = tmp_path / name
    assert write_recording(path, layout=layout, frames=frames, progress=False) == 3
    with open_recording(path) as rec:
        assert rec.layout == layout
        got = list(rec.depth_frames())
        assert len(got) == 3
        for ref, f in zip(frames, got, strict=True):
            np.testing.assert_allclose(f.depth_m, ref.depth_m, atol=1e-6)
            assert (f.depth_m[0, :3] == 0).all()
            assert f.intrinsics.fx == pytest.approx(ref.intrinsics.fx)
            assert f.intrinsics.fy == pytest.approx(ref.intrinsics.fy)
            assert (f.intrinsics.cx, f.intrinsics.cy) == pytest.approx(
                (ref.intrinsics.cx, ref.intrinsics.cy)
            )
            assert (f.intrinsics.width, f.intrinsics.height) == (64, 48)
            assert f.stamp_ns == ref.stamp_ns
            assert f.log_time_ns == ref.log_time_ns
            assert f.index == ref.index
            np.testing.assert_array_equal(f.color, ref.color)
            assert f.color_intrinsics.fx == pytest.approx(ref.color_intrinsics.fx)
            np.testing.assert_allclose(f.T_color_depth, ref.T_color_depth, atol=2e-6)
            np.testing.assert_array_equal(f.ground_truth.object_ids, ref.ground_truth.object_ids)
            np.testing.assert_array_equal(
                f.ground_truth.affordance_ids, ref.ground_truth.affordance_ids
            )
            if layout.startswith("sdk"):
                assert f.frame_id == "Depth_0" and f.color_frame_id == "Color_0"
            else:
                assert f.frame_id == "camera_depth_optical_frame"
        messages = list(rec.messages())
        assert [m.log_time_ns for m in messages] == sorted(m.log_time_ns for m in messages)
        assert all(m.cdr[:4] == b"\x00\x01\x00\x00" for m in messages)  # CDR little endian
        assert all("/msg/" in m.msgtype and m.msgdef for m in messages)


@pytest.mark.parametrize("layout", ["sdk-bag", "sdk-bag-249", "sdk-db3"])
def test_sdk_depth_units(tmp_path, scene, layout):
    """Depth Units other than 1 mm: the option (bag, db3) or the trailing float (2.49+)."""
    frames = scene.make_frames(2, depth_scale=0.0001)
    path = tmp_path / ("rec.db3" if layout == "sdk-db3" else "rec.bag")
    write_recording(path, layout=layout, frames=frames, progress=False)
    with open_recording(path) as rec:
        assert rec.depth_scale() == pytest.approx(0.0001)
        got = list(rec.depth_frames())
    assert got[0].depth_scale == pytest.approx(0.0001)
    np.testing.assert_allclose(got[1].depth_m, frames[1].depth_m, atol=1e-6)


def test_sdk_249_trailing_float_breaks_strict_parsers(tmp_path, scene):
    path = tmp_path / "rec.bag"
    write_recording(path, layout="sdk-bag-249", frames=scene.make_frames(1), progress=False)
    store = get_typestore(Stores.ROS1_NOETIC)
    with Reader1(path) as reader:
        conn = next(c for c in reader.connections if c.topic.endswith("Depth_0/image/data"))
        # the bag declares the standard definition ...
        assert "float32 depth_units" not in conn.msgdef.data
        raw = next(raw for _, _, raw in reader.messages(connections=[conn]))
    # ... but appends 4 bytes: the float32 depth units
    assert struct.unpack("<f", raw[-4:])[0] == pytest.approx(0.001)
    with pytest.raises(Exception):  # noqa: B017 - rosbags raises a size-mismatch assertion
        store.deserialize_ros1(raw, "sensor_msgs/msg/Image")
    with open_recording(path) as rec:
        assert rec.layout == "sdk-bag-249"
        assert next(rec.depth_frames()).depth_m.shape == (48, 64)


def test_sdk_bag_topics_like_the_sdk(tmp_path, scene):
    path = tmp_path / "rec.bag"
    write_recording(path, layout="sdk-bag", frames=scene.make_frames(2), progress=False)
    with Reader1(path) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        store = get_typestore(Stores.ROS1_NOETIC)
        info = next(
            store.deserialize_ros1(raw, c.msgtype)
            for c, _, raw in reader.messages()
            if c.topic == "/device_0/sensor_0/Depth_0/info/camera_info"
        )
    assert topics["/file_version"] == "std_msgs/msg/UInt32"
    assert topics["/device_0/sensor_0/option/Depth Units/value"] == "std_msgs/msg/Float32"
    assert topics["/device_0/sensor_0/Depth_0/info"] == "realsense_msgs/msg/StreamInfo"
    assert topics["/device_0/sensor_1/Color_0/tf/0"] == "geometry_msgs/msg/Transform"
    assert info.K[0] > 0 and not info.P.any() and not info.R.any()  # only K, like the SDK


def test_sdk_db3_is_strings(tmp_path, scene):
    path = tmp_path / "rec.db3"
    write_recording(path, layout="sdk-db3", frames=scene.make_frames(1), progress=False)
    assert path.is_file()
    with Reader2(path) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
    assert topics["/device_0/sensor_0/Depth_0/info/camera_info"] == "std_msgs/msg/String"
    assert topics["/device_0/sensor_0/option/Depth_Units/value"] == "std_msgs/msg/String"
    assert topics["/device_0/sensor_1/Color_0/tf/0"] == "std_msgs/msg/String"
    assert topics["/device_0/sensor_0/Depth_0/image/data"] == "sensor_msgs/msg/Image"


def test_stride_and_range(tmp_path, scene):
    path = tmp_path / "rec.bag"
    write_recording(path, layout="realsense-ros1", frames=scene.make_frames(6), progress=False)
    with open_recording(path) as rec:
        assert [f.index for f in rec.depth_frames(stride=2)] == [0, 2, 4]
        window = rec.depth_frames(start_ns=40_000_000, end_ns=140_000_000)
        assert [f.index for f in window] == [2, 3, 4]


def test_layout_override_and_depth_topic(tmp_path, scene):
    path = tmp_path / "rec.bag"
    write_recording(path, layout="realsense-ros1", frames=scene.make_frames(1), progress=False)
    with open_recording(path, depth_topic="/camera/depth/image_rect_raw") as rec:
        assert rec.depth_topics == ["/camera/depth/image_rect_raw"]
    with pytest.raises(LayoutError, match="not in the recording"):
        open_recording(path, depth_topic="/nope")
    with pytest.raises(LayoutError, match="does not fit"):
        open_recording(path, layout="sdk-db3")
    with pytest.raises(
        LayoutError, match="unknown layout 'sdk-bag-2'; choose one of realsense-ros1"
    ):
        open_recording(path, layout="sdk-bag-2")


def test_one_layout_list_behind_every_command(tmp_path, scene) -> None:
    """Every --layout choice and writer comes from the Layout enum, afford-mcap read-only."""
    from afford_logs.cli.main import main

    names = [layout.value for layout in Layout]
    assert names == [
        "realsense-ros1",
        "realsense-ros2",
        "sdk-bag",
        "sdk-bag-249",
        "sdk-db3",
        "afford-mcap",
    ]
    assert list(WRITABLE_LAYOUTS) == names[:-1]
    assert Layout.parse("sdk-db3") is Layout.SDK_DB3
    assert is_depth_units_topic("/device_0/sensor_0/option/Depth Units/value")
    assert not is_depth_units_topic("/device_0/sensor_0/option/Depth Units/description")
    assert [x for x in Layout if x.is_sdk] == [Layout.SDK_BAG, Layout.SDK_BAG_249, Layout.SDK_DB3]
    choices = {}
    for path in (("convert",), ("synth", "recording")):
        cmd, ctx = main, click.Context(main)
        for name in path:
            cmd = cmd.get_command(ctx, name)
        option = next(p for p in cmd.params if p.name == "layout")
        choices[path[-1]] = list(option.type.choices)
    assert choices == {"convert": names, "recording": names[:-1]}
    # info takes any name and the library says which it knows
    path = tmp_path / "rec.bag"
    write_recording(path, layout=Layout.SDK_BAG, frames=scene.make_frames(1), progress=False)
    result = CliRunner().invoke(main, ["info", str(path), "--layout", "sdk"])
    assert result.exit_code != 0 and "choose one of realsense-ros1, realsense-ros2" in result.output


def test_writer_rejects_bad_container(tmp_path, scene):
    with pytest.raises(OutputError, match="cannot be written"):
        write_recording(
            tmp_path / "x.mcap", layout="sdk-bag", frames=scene.make_frames(1), progress=False
        )
    assert not list(tmp_path.iterdir())


def test_missing_recording(tmp_path):
    with pytest.raises(RecordingError, match="does not exist"):
        open_recording(tmp_path / "none.bag")
