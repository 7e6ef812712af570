"""A hand-made realsense-ros2 recording: 32FC1 depth, an aligned depth stream, bgr8 colour."""

from __future__ import annotations

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from afford_logs.io.bags import open_recording
from afford_logs.io.mcap_out import decode_pointcloud2
from afford_logs.pipeline import convert_recording

NS = "/camera/camera"
W, H = 12, 10


def _write(path):
    store = get_typestore(Stores.ROS2_HUMBLE)
    t = store.types

    def header(k, frame):
        return t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=50, nanosec=k * 1000), frame_id=frame
        )

    def image(k, frame, arr, enc):
        return t["sensor_msgs/msg/Image"](
            header=header(k, frame),
            height=H,
            width=W,
            encoding=enc,
            is_bigendian=0,
            step=arr.nbytes // H,
            data=np.frombuffer(arr.tobytes(), np.uint8),
        )

    def info(k, frame, f):
        roi = t["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        return t["sensor_msgs/msg/CameraInfo"](
            header=header(k, frame),
            height=H,
            width=W,
            distortion_model="plumb_bob",
            d=np.zeros(5),
            k=np.array([f, 0, 6, 0, f, 5, 0, 0, 1.0]),
            r=np.eye(3).ravel(),
            p=np.array([f, 0, 6, 0, 0, f, 5, 0, 0, 0, 1, 0.0]),
            binning_x=0,
            binning_y=0,
            roi=roi,
        )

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
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], 1000 + k * 10**7, store.serialize_cdr(msg, msgtype))

        for k in range(2):
            put(
                f"{NS}/depth/image_rect_raw",
                "sensor_msgs/msg/Image",
                k,
                image(k, "d", metres, "32FC1"),
            )
            put(f"{NS}/depth/camera_info", "sensor_msgs/msg/CameraInfo", k, info(k, "d", 8.0))
            put(
                f"{NS}/aligned_depth_to_color/image_raw",
                "sensor_msgs/msg/Image",
                k,
                image(k, "c", aligned, "16UC1"),
            )
            put(
                f"{NS}/aligned_depth_to_color/camera_info",
                "sensor_msgs/msg/CameraInfo",
                k,
                info(k, "c", 12.0),
            )
            put(f"{NS}/color/image_raw", "sensor_msgs/msg/Image", k, image(k, "c", bgr, "bgr8"))
            put(f"{NS}/color/camera_info", "sensor_msgs/msg/CameraInfo", k, info(k, "c", 12.0))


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


def _pose(rot_z_deg: float, t: tuple[float, float, float]) -> np.ndarray:
    a = np.deg2rad(rot_z_deg)
    T = np.eye(4)
    T[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    T[:3, 3] = t
    return T


def test_extrinsics_from_a_tf_static_tree(tmp_path):
    """realsense-ros1 without extrinsics/depth_to_color: compose /tf_static like tf2 does."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.typesys import get_types_from_msg

    from afford_logs.io.ros import matrix_to_quat

    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(
        get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage")
    )
    t = store.types
    optical = np.array(
        [[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1.0]]
    )  # x fwd -> z fwd
    edges = {
        ("camera_link", "camera_depth_frame"): _pose(0, (0, 0, 0)),
        ("camera_depth_frame", "camera_depth_optical_frame"): optical,
        ("camera_link", "camera_color_frame"): _pose(1.5, (0.0, 0.015, 0.0003)),
        ("camera_color_frame", "camera_color_optical_frame"): optical,
    }

    def header(k, frame):
        return t["std_msgs/msg/Header"](
            seq=k, stamp=t["builtin_interfaces/msg/Time"](sec=1, nanosec=k), frame_id=frame
        )

    def tstamped(parent, child, T):
        x, y, z, w = matrix_to_quat(T[:3, :3])
        return t["geometry_msgs/msg/TransformStamped"](
            header=header(0, parent),
            child_frame_id=child,
            transform=t["geometry_msgs/msg/Transform"](
                translation=t["geometry_msgs/msg/Vector3"](x=T[0, 3], y=T[1, 3], z=T[2, 3]),
                rotation=t["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
            ),
        )

    def image(frame, arr, enc):
        return t["sensor_msgs/msg/Image"](
            header=header(0, frame),
            height=H,
            width=W,
            encoding=enc,
            is_bigendian=0,
            step=arr.nbytes // H,
            data=np.frombuffer(arr.tobytes(), np.uint8),
        )

    def info(frame):
        roi = t["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        return t["sensor_msgs/msg/CameraInfo"](
            header=header(0, frame),
            height=H,
            width=W,
            distortion_model="plumb_bob",
            D=np.zeros(5),
            K=np.array([9.0, 0, 6, 0, 9, 5, 0, 0, 1]),
            R=np.eye(3).ravel(),
            P=np.zeros(12),
            binning_x=0,
            binning_y=0,
            roi=roi,
        )

    path = tmp_path / "rs1.bag"
    with Writer1(path) as w:

        def put(topic, msgtype, msg):
            conn = w.add_connection(topic, msgtype, typestore=store)
            w.write(conn, 5, store.serialize_ros1(msg, msgtype))

        tf = t["tf2_msgs/msg/TFMessage"](
            transforms=[tstamped(p, c, T) for (p, c), T in edges.items()]
        )
        put("/tf_static", "tf2_msgs/msg/TFMessage", tf)
        put(
            "/camera/depth/image_rect_raw",
            "sensor_msgs/msg/Image",
            image("camera_depth_optical_frame", np.full((H, W), 900, np.uint16), "16UC1"),
        )
        put(
            "/camera/depth/camera_info",
            "sensor_msgs/msg/CameraInfo",
            info("camera_depth_optical_frame"),
        )
        put(
            "/camera/color/image_raw",
            "sensor_msgs/msg/Image",
            image("camera_color_optical_frame", np.zeros((H, W, 3), np.uint8), "rgb8"),
        )
        put(
            "/camera/color/camera_info",
            "sensor_msgs/msg/CameraInfo",
            info("camera_color_optical_frame"),
        )
    T_link_depth = edges[("camera_link", "camera_depth_frame")] @ optical
    T_link_color = edges[("camera_link", "camera_color_frame")] @ optical
    expected = np.linalg.inv(T_link_color) @ T_link_depth
    with open_recording(path) as rec:
        assert rec.layout == "realsense-ros1"
        frame = next(rec.depth_frames())
    np.testing.assert_allclose(frame.T_color_depth, expected, atol=1e-9)
    assert frame.T_color_depth[0, 3] == pytest.approx(0.015, abs=1e-3)  # colour 15 mm to the left
