"""Hand-made realsense-ros recordings: 32FC1 depth, an aligned depth stream, bgr8 colour, tf."""

from __future__ import annotations

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2

from afford_logs.convert import convert_recording
from afford_logs.io.bags import open_recording
from afford_logs.io.pointcloud2 import decode_pointcloud2
from afford_logs.io.ros import ros1_store, ros2_store
from afford_logs.io.ros_msgs import MessageBuilder
from afford_logs.types import Intrinsics

NS = "/camera/camera"
W, H = 12, 10
IMAGE, CAMERA_INFO = "sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo"


def _intrinsics(f: float) -> Intrinsics:
    return Intrinsics(W, H, f, f, 6.0, 5.0, distortion=(0.0,) * 5)


def _write(path):
    m = MessageBuilder(ros2_store(), ros2=True)
    metres = np.full((H, W), 1.5, np.float32)
    metres[0, 0] = np.nan
    metres[0, 1] = 0.0
    aligned = np.full((H, W), 1200, np.uint16)
    bgr = np.zeros((H, W, 3), np.uint8)
    bgr[..., 0] = 200  # blue in bgr8
    with Writer2(path, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}

        def put(topic, msgtype, k, msg):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=m.store)
            writer.write(conns[topic], 1000 + k * 10**7, m.serialize(msg, msgtype))

        for k in range(2):
            stamp = {"stamp_ns": 50 * 10**9 + k * 1000}
            for stream, frame, arr, enc, f in (
                ("depth", "d", metres, "32FC1", 8.0),
                ("aligned_depth_to_color", "c", aligned, "16UC1", 12.0),
            ):
                image = m.image(arr, encoding=enc, frame_id=frame, **stamp)
                put(
                    f"{NS}/{stream}/image_{'rect_raw' if stream == 'depth' else 'raw'}",
                    IMAGE,
                    k,
                    image,
                )
                info = m.camera_info(_intrinsics(f), frame_id=frame, **stamp)
                put(f"{NS}/{stream}/camera_info", CAMERA_INFO, k, info)
            put(
                f"{NS}/color/image_raw",
                IMAGE,
                k,
                m.image(bgr, encoding="bgr8", frame_id="c", **stamp),
            )
            info = m.camera_info(_intrinsics(12.0), frame_id="c", **stamp)
            put(f"{NS}/color/camera_info", CAMERA_INFO, k, info)


def test_two_depth_streams_32fc1_and_aligned(tmp_path):
    src = tmp_path / "rs2"  # a rosbag2 folder with mcap storage
    _write(src)
    with open_recording(src) as rec:
        assert rec.layout == "realsense-ros2"
        assert rec.depth_topics == [
            f"{NS}/depth/image_rect_raw",
            f"{NS}/aligned_depth_to_color/image_raw",
        ]
        raw = list(rec.depth_frames())
        aligned = list(rec.depth_frames(topics=[rec.depth_topics[1]]))
    assert len(raw) == 2 and raw[0].intrinsics.fx == 8.0
    assert raw[0].depth_m[0, 0] == 0.0 and raw[0].depth_m[0, 1] == 0.0  # NaN and 0 invalid
    assert raw[0].depth_m[5, 5] == pytest.approx(1.5)
    assert raw[0].T_color_depth is None  # no extrinsics in the recording
    assert aligned[0].depth_m[5, 5] == pytest.approx(1.2)
    np.testing.assert_array_equal(aligned[0].T_color_depth, np.eye(4))
    assert tuple(aligned[0].color[3, 3]) == (0, 0, 200)  # bgr8 -> rgb
    dst = tmp_path / "out.mcap"
    summary = convert_recording(src=src, dst=dst, progress=False)
    assert summary["frames"] == 4
    with open_recording(dst) as out:
        counts = {t.topic: t.count for t in out.topics}
    with dst.open("rb") as f:
        topic = f"{NS}/aligned_depth_to_color/points"
        clouds = [m.data for _, _, m in make_reader(f).iter_messages(topics=[topic])]
    assert counts[f"{NS}/depth/points"] == 2 and counts[f"{NS}/aligned_depth_to_color/points"] == 2
    arr, frame_id, _ = decode_pointcloud2(clouds[0])
    assert frame_id == "c" and len(arr) == W * H
    rgb = arr["rgb"].view(np.uint32)
    assert ((rgb & 0xFF) == 200).all() and not (rgb >> 8 & 0xFFFF).any()


def test_extrinsics_from_a_tf_static_tree(tmp_path, scene):
    """realsense-ros1 without extrinsics/depth_to_color: compose /tf_static like tf2 does."""
    m = MessageBuilder(ros1_store(), ros2=False)
    optical = np.array(
        [[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1.0]]
    )  # x fwd -> z fwd
    edges = {
        ("camera_link", "camera_depth_frame"): scene.pose(0, (0, 0, 0)),
        ("camera_depth_frame", "camera_depth_optical_frame"): optical,
        ("camera_link", "camera_color_frame"): scene.pose(1.5, (0.0, 0.015, 0.0003)),
        ("camera_color_frame", "camera_color_optical_frame"): optical,
    }
    tf = m.tf_message([(p, c, T) for (p, c), T in edges.items()], stamp_ns=10**9)
    path = tmp_path / "rs1.bag"
    with Writer1(path) as w:

        def put(topic, msgtype, msg):
            conn = w.add_connection(topic, msgtype, typestore=m.store)
            w.write(conn, 5, m.serialize(msg, msgtype))

        put("/tf_static", "tf2_msgs/msg/TFMessage", tf)
        for stream, arr, enc in (
            ("depth", np.full((H, W), 900, np.uint16), "16UC1"),
            ("color", np.zeros((H, W, 3), np.uint8), "rgb8"),
        ):
            frame = f"camera_{stream}_optical_frame"
            topic = "image_rect_raw" if stream == "depth" else "image_raw"
            image = m.image(arr, encoding=enc, stamp_ns=10**9, frame_id=frame)
            put(f"/camera/{stream}/{topic}", IMAGE, image)
            # K only, P zero (as the SDK writes it): intrinsics still come from K
            info = m.camera_info(_intrinsics(9.0), stamp_ns=10**9, frame_id=frame, k_only=True)
            put(f"/camera/{stream}/camera_info", CAMERA_INFO, info)
    T_link_depth = edges[("camera_link", "camera_depth_frame")] @ optical
    T_link_color = edges[("camera_link", "camera_color_frame")] @ optical
    expected = np.linalg.inv(T_link_color) @ T_link_depth
    with open_recording(path) as rec:
        assert rec.layout == "realsense-ros1"
        frame = next(rec.depth_frames())
        depth_frame, color_frame, T_depth_color = rec.color_edge()
    np.testing.assert_allclose(frame.T_color_depth, expected, atol=1e-9)
    assert frame.T_color_depth[0, 3] == pytest.approx(0.015, abs=1e-3)  # colour 15 mm to the left
    assert frame.intrinsics.fx == 9.0
    # the /tf_static edge convert writes: the colour camera's pose in the depth frame
    assert (depth_frame, color_frame) == (
        "camera_depth_optical_frame",
        "camera_color_optical_frame",
    )
    np.testing.assert_allclose(T_depth_color, np.linalg.inv(expected), atol=1e-9)
