"""Bad input: one-line error, non-zero exit, no output file and no leftovers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from rosbags.rosbag1 import Writer as Writer1
from rosbags.typesys import Stores, get_typestore

from afford_logs.atomic import atomic_output
from afford_logs.cli.main import main
from afford_logs.errors import OutputError, RecordingError
from afford_logs.io.bags import open_recording
from afford_logs.io.writers import write_recording


def run_convert(src: Path, dst: Path, *extra: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, ["convert", str(src), "-o", str(dst), "--quiet", *extra])
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    return result.exit_code, result.output


def assert_one_line_error(code: int, output: str, *needles: str) -> None:
    assert code != 0
    lines = output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), output
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert "Traceback" not in output


def assert_nothing_written(folder: Path, keep: set[str]) -> None:
    assert {p.name for p in folder.iterdir()} == keep


def write_depth_only_bag(path: Path, *, encoding: str = "16UC1", camera_info: bool = False) -> None:
    """A realsense-ros1-like bag written by hand with rosbags (no afford-logs writer)."""
    store = get_typestore(Stores.ROS1_NOETIC)
    t = store.types
    depth = np.full((8, 10), 1000, np.uint16)
    with Writer1(path) as writer:
        conn = writer.add_connection(
            "/camera/depth/image_rect_raw", "sensor_msgs/msg/Image", typestore=store
        )
        info_conn = (
            writer.add_connection(
                "/camera/depth/camera_info", "sensor_msgs/msg/CameraInfo", typestore=store
            )
            if camera_info
            else None
        )
        for k in range(2):
            header = t["std_msgs/msg/Header"](
                seq=k,
                stamp=t["builtin_interfaces/msg/Time"](sec=100 + k, nanosec=0),
                frame_id="cam",
            )
            img = t["sensor_msgs/msg/Image"](
                header=header,
                height=8,
                width=10,
                encoding=encoding,
                is_bigendian=0,
                step=20,
                data=depth.view(np.uint8).ravel(),
            )
            writer.write(conn, k * 10**8, store.serialize_ros1(img, "sensor_msgs/msg/Image"))
            if info_conn is not None:
                roi = t["sensor_msgs/msg/RegionOfInterest"](
                    x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
                )
                info = t["sensor_msgs/msg/CameraInfo"](
                    header=header,
                    height=8,
                    width=10,
                    distortion_model="plumb_bob",
                    D=np.zeros(5),
                    K=np.array([5.0, 0, 5, 0, 5, 4, 0, 0, 1]),
                    R=np.eye(3).ravel(),
                    P=np.zeros(12),
                    binning_x=0,
                    binning_y=0,
                    roi=roi,
                )
                writer.write(
                    info_conn, k * 10**8, store.serialize_ros1(info, "sensor_msgs/msg/CameraInfo")
                )


@pytest.mark.parametrize(
    ("layout", "name"),
    [("realsense-ros1", "rec.bag"), ("sdk-db3", "rec.db3"), ("realsense-ros2", "rec.mcap")],
)
def test_truncated_recording(tmp_path, scene, layout, name):
    src = tmp_path / name
    write_recording(src, layout=layout, frames=scene.make_frames(3), progress=False)
    data = src.read_bytes()
    src.write_bytes(data[: len(data) // 2])
    code, out = run_convert(src, tmp_path / "out.mcap")
    assert_one_line_error(code, out, name)
    assert_nothing_written(tmp_path, {name})


@pytest.mark.parametrize(
    ("name", "content"),
    [("notes.bag", b"hello, not a bag\n" * 40), ("notes.txt", b"x"), ("empty.mcap", b"")],
)
def test_not_a_recording(tmp_path, name, content):
    src = tmp_path / name
    src.write_bytes(content)
    code, out = run_convert(src, tmp_path / "out.mcap")
    assert_one_line_error(code, out, name)
    assert_nothing_written(tmp_path, {name})


def test_missing_camera_info_names_topic_and_fix(tmp_path):
    src = tmp_path / "rec.bag"
    write_depth_only_bag(src)
    code, out = run_convert(src, tmp_path / "out.mcap")
    assert_one_line_error(code, out, "/camera/depth/camera_info", "--intrinsics fx,fy,cx,cy")
    assert_nothing_written(tmp_path, {"rec.bag"})
    # the fix the message names works
    code, out = run_convert(src, tmp_path / "out.mcap", "--intrinsics", "5,5,5,4")
    assert code == 0, out
    with open_recording(tmp_path / "out.mcap") as rec:
        frame = next(rec.depth_frames())
    assert (frame.intrinsics.fx, frame.intrinsics.width, frame.intrinsics.height) == (5.0, 10, 8)
    # info still works and says what is missing
    result = CliRunner().invoke(main, ["info", str(src)])
    assert result.exit_code == 0 and "no camera_info" in result.output


def test_unknown_depth_encoding(tmp_path):
    src = tmp_path / "rec.bag"
    write_depth_only_bag(src, encoding="yuv422", camera_info=True)
    code, out = run_convert(src, tmp_path / "out.mcap")
    assert_one_line_error(code, out, "/camera/depth/image_rect_raw", "yuv422")
    assert_nothing_written(tmp_path, {"rec.bag"})


def test_existing_output_needs_force(tmp_path, scene):
    src = tmp_path / "rec.bag"
    write_recording(src, layout="realsense-ros1", frames=scene.make_frames(1), progress=False)
    dst = tmp_path / "out.mcap"
    dst.write_bytes(b"precious")
    code, out = run_convert(src, dst)
    assert_one_line_error(code, out, "out.mcap", "--force")
    assert dst.read_bytes() == b"precious"
    assert_nothing_written(tmp_path, {"rec.bag", "out.mcap"})
    code, out = run_convert(src, dst, "--force")
    assert code == 0 and dst.read_bytes()[:8] == b"\x89MCAP0\r\n"


def test_output_equal_to_input(tmp_path, scene):
    src = tmp_path / "rec.mcap"
    write_recording(src, layout="realsense-ros2", frames=scene.make_frames(1), progress=False)
    before = src.read_bytes()
    code, out = run_convert(src, src, "--force")
    assert_one_line_error(code, out, "is the input")
    assert src.read_bytes() == before
    assert_nothing_written(tmp_path, {"rec.mcap"})


def test_atomic_output_removes_partial_file(tmp_path):
    dst = tmp_path / "out.bin"
    with pytest.raises(RuntimeError), atomic_output(dst) as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("boom")
    assert not list(tmp_path.iterdir())
    with atomic_output(dst) as tmp:
        tmp.mkdir()
        (tmp / "a").write_text("x")
    assert (dst / "a").read_text() == "x"
    with pytest.raises(OutputError, match="does not exist"):
        atomic_output(tmp_path / "nope" / "x.mcap").__enter__()


def test_bad_depth_shape_in_frames(tmp_path):
    with pytest.raises(RecordingError, match="stride"):
        src = tmp_path / "rec.bag"
        write_depth_only_bag(src, camera_info=True)
        with open_recording(src) as rec:
            next(rec.depth_frames(stride=0))
