"""convert: output MCAP validity (CRC, mcap_ros2, Rerun), geometry, afford-mcap read-back, CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from afford_logs.cli.main import main
from afford_logs.convert import convert_recording
from afford_logs.errors import LayoutError
from afford_logs.io.bags import open_recording
from afford_logs.io.pointcloud2 import decode_pointcloud2
from afford_logs.io.writers import write_recording

LAYOUTS = [
    ("realsense-ros1", "rec.bag", "/camera/depth/points"),
    ("realsense-ros2", "rec.db3", "/camera/camera/depth/points"),
    ("realsense-ros2", "rec.mcap", "/camera/camera/depth/points"),
    ("sdk-bag", "rec.bag", "/device_0/sensor_0/Depth_0/points"),
    ("sdk-bag-249", "rec.bag", "/device_0/sensor_0/Depth_0/points"),
    ("sdk-db3", "rec.db3", "/device_0/sensor_0/Depth_0/points"),
]


def read_mcap(path: Path) -> list[tuple[str, str, object, int, bytes]]:
    """Return (topic, schema, decoded, log_time, raw) of every message, CRCs validated."""
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()], validate_crcs=True)
        header = reader.get_header()
        assert header.profile == "ros2"
        summary = reader.get_summary()
        assert all(s.encoding == "ros2msg" for s in summary.schemas.values())
        assert all(c.message_encoding == "cdr" for c in summary.channels.values())
        return [
            (ch.topic, sc.name, dec, msg.log_time, msg.data)
            for sc, ch, msg, dec in reader.iter_decoded_messages()
        ]


@pytest.mark.parametrize(("layout", "name", "points_topic"), LAYOUTS)
def test_convert_every_layout(tmp_path, scene, layout, name, points_topic):
    frames = scene.make_frames(2)
    src = tmp_path / name
    write_recording(src, layout=layout, frames=frames, progress=False)
    dst = tmp_path / "out.mcap"
    summary = convert_recording(src=src, dst=dst, progress=False)
    assert summary["frames"] == 2 and summary["points_topics"] == [points_topic]
    msgs = read_mcap(dst)
    clouds = [m for m in msgs if m[0] == points_topic]
    assert len(clouds) == 2
    _, schema, cloud, log_time, raw = clouds[0]
    assert schema == "sensor_msgs/msg/PointCloud2"
    assert [(f.name, f.offset, f.datatype) for f in cloud.fields] == [
        ("x", 0, 7),
        ("y", 4, 7),
        ("z", 8, 7),
        ("rgb", 12, 7),
    ]
    assert cloud.point_step == 16 and cloud.height == 1 and cloud.is_dense
    assert log_time == frames[0].log_time_ns
    stamp = cloud.header.stamp.sec * 1_000_000_000 + cloud.header.stamp.nanosec
    assert stamp == frames[0].stamp_ns
    # geometry: plane points on the plane, box points on the box face (noise-free input)
    arr, frame_id, _ = decode_pointcloud2(raw)
    pts = np.stack([arr["x"], arr["y"], arr["z"]], axis=1).astype(np.float64)
    assert len(pts) == 64 * 48 - 3
    on_box = np.abs(pts[:, 2] - scene.box_z) < 1e-3
    plane_err = np.abs(pts[~on_box] @ scene.plane_n - scene.plane_d)
    assert on_box.sum() > 100 and plane_err.mean() < 0.01 and plane_err.max() < 0.003
    # colour came through (the scene's red channel grows left to right)
    rgb = arr["rgb"].view(np.uint32)
    red, green = (rgb >> 16) & 0xFF, (rgb >> 8) & 0xFF
    T, ci = scene.T_color_depth, frames[0].color_intrinsics
    pc = pts @ T[:3, :3].T + T[:3, 3]
    u = np.rint(pc[:, 0] / pc[:, 2] * ci.fx + ci.cx).astype(int)
    v = np.rint(pc[:, 1] / pc[:, 2] * ci.fy + ci.cy).astype(int)
    inside = (u >= 0) & (u < 64) & (v >= 0) & (v < 48)
    assert inside.sum() > 500
    np.testing.assert_array_equal(red[inside], u[inside] * 255 // 64)
    np.testing.assert_array_equal(green[inside], v[inside] * 255 // 48)
    assert not red[~inside].any()
    # camera info in ROS 2 form with P filled, and /tf_static with the extrinsics
    infos = [m[2] for m in msgs if m[1] == "sensor_msgs/msg/CameraInfo"]
    assert infos and all(np.asarray(ci.p)[0] > 0 and np.asarray(ci.k)[0] > 0 for ci in infos)
    tfs = [m[2] for m in msgs if m[0] == "/tf_static"]
    assert tfs and tfs[0].transforms
    assert any(m[0].endswith("image_rect_raw") or m[0].endswith("image/data") for m in msgs)


def test_convert_output_reads_back_as_afford_mcap(tmp_path, scene):
    frames = scene.make_frames(3)
    src = tmp_path / "rec.db3"
    write_recording(src, layout="sdk-db3", frames=frames, progress=False)
    dst = tmp_path / "out.mcap"
    convert_recording(src=src, dst=dst, progress=False)
    with open_recording(dst) as rec:
        assert rec.layout == "afford-mcap"
        got = list(rec.depth_frames())
    assert len(got) == 3
    for ref, f in zip(frames, got, strict=True):
        np.testing.assert_allclose(f.depth_m, ref.depth_m, atol=1e-6)
        assert f.intrinsics.fx == pytest.approx(ref.intrinsics.fx)
        assert f.stamp_ns == ref.stamp_ns and f.log_time_ns == ref.log_time_ns
        np.testing.assert_array_equal(f.color, ref.color)
        np.testing.assert_allclose(f.T_color_depth, ref.T_color_depth, atol=1e-5)
        np.testing.assert_array_equal(f.ground_truth.object_ids, ref.ground_truth.object_ids)
    # and converting the converted file again works (infer reads convert outputs this way)
    again = tmp_path / "again.mcap"
    assert convert_recording(src=dst, dst=again, progress=False)["frames"] == 3
    first, second = read_mcap(dst), read_mcap(again)
    assert sorted((m[0], m[3]) for m in first) == sorted((m[0], m[3]) for m in second)
    with open_recording(again) as rec:
        np.testing.assert_allclose(next(rec.depth_frames()).depth_m, frames[0].depth_m, atol=1e-6)


def test_points_only_stride_voxel(tmp_path, scene):
    src = tmp_path / "rec.bag"
    write_recording(src, layout="realsense-ros1", frames=scene.make_frames(4), progress=False)
    dst = tmp_path / "out.mcap"
    convert_recording(src=src, dst=dst, points_only=True, stride=2, voxel_m=0.05, progress=False)
    msgs = read_mcap(dst)
    topics = {m[0] for m in msgs}
    assert topics == {"/camera/depth/points", "/camera/depth/camera_info", "/tf_static"}
    clouds = [m for m in msgs if m[0] == "/camera/depth/points"]
    assert [m[3] for m in clouds] == [0, 2 * 33_333_333]
    arr, _, _ = decode_pointcloud2(clouds[0][4])
    pts = np.stack([arr["x"], arr["y"], arr["z"]], axis=1)
    keys = np.floor(pts / 0.05).astype(int)
    assert 10 < len(pts) < (64 * 48 - 3) * 0.7
    assert len(np.unique(keys, axis=0)) == len(pts)  # one point per 5 cm voxel
    with open_recording(dst) as rec, pytest.raises(LayoutError, match="points-only"):
        next(rec.depth_frames())


def test_rerun_reads_points3d(tmp_path, scene):
    rerun = Path(sys.executable).with_name("rerun")
    if not rerun.exists():
        pytest.skip("rerun CLI not installed beside the interpreter")
    src = tmp_path / "rec.bag"
    write_recording(src, layout="sdk-bag", frames=scene.make_frames(1), progress=False)
    dst = tmp_path / "out.mcap"
    convert_recording(src=src, dst=dst, points_only=True, progress=False)
    rrd = tmp_path / "out.rrd"
    subprocess.run(
        [rerun, "mcap", "convert", dst, "-o", rrd], check=True, capture_output=True, timeout=120
    )
    printed = subprocess.run(
        [rerun, "rrd", "print", rrd], check=True, capture_output=True, text=True, timeout=120
    ).stdout
    lines = [ln for ln in printed.splitlines() if "/device_0/sensor_0/Depth_0/points" in ln]
    assert any("Points3D:positions" in ln for ln in lines)
    assert any("Points3D:rgb" in ln for ln in lines)
    # Rerun's own structural / timeline check: every channel "ok"
    check = subprocess.run(
        [rerun, "mcap", "check", dst], capture_output=True, text=True, timeout=120
    ).stdout
    rows = [ln for ln in check.splitlines() if "/device_0/" in ln or "/tf_static" in ln]
    assert rows and all(ln.split()[0] == "ok" for ln in rows), check


def test_real_recording_converts(tmp_path, real_bag):
    dst = tmp_path / "real.mcap"
    summary = convert_recording(src=real_bag, dst=dst, progress=False)
    msgs = read_mcap(dst)
    clouds = [m for m in msgs if m[1] == "sensor_msgs/msg/PointCloud2"]
    assert len(clouds) == 2 and summary["frames"] == 2
    for *_, raw in clouds:
        arr, frame_id, _ = decode_pointcloud2(raw)
        z = arr["z"]
        assert frame_id == "Depth_0"
        assert 0.95 * 640 * 480 > len(z) > 0.9 * 640 * 480  # 93% valid pixels
        assert z.min() >= 0.3
        assert 0.3 <= np.percentile(z, 2) and np.percentile(z, 95) <= 2.0
        assert float(np.median(z)) == pytest.approx(1.47, abs=0.03)
        assert "rgb" in arr.dtype.names
    info = next(m[2] for m in msgs if m[0] == "/device_0/sensor_0/Depth_0/camera_info")
    k = np.asarray(info.k)
    assert (k[0], k[4], k[2], k[5]) == pytest.approx((390.43, 390.43, 331.39, 242.19), abs=0.01)
    assert np.asarray(info.p)[0] == pytest.approx(390.43, abs=0.01)
    color = next(m[2] for m in msgs if m[0] == "/device_0/sensor_1/Color_0/camera_info")
    assert np.asarray(color.k)[0] == pytest.approx(613.20, abs=0.01)


def test_cli_info_real(real_bag):
    result = CliRunner().invoke(main, ["info", str(real_bag)])
    assert result.exit_code == 0, result.output
    assert "sdk-bag" in result.output and "640x480" in result.output
    assert "/device_0/sensor_0/Depth_0/image/data" in result.output
    assert "/device_0/sensor_0/option/Depth Units/value" in result.output
    result = CliRunner().invoke(main, ["info", "--json", str(real_bag)])
    data = json.loads(result.output)
    assert data["depth_frames"] == 2 and data["depth_scale"] == pytest.approx(0.001)
    assert data["intrinsics"]["fx"] == pytest.approx(390.43, abs=0.01)
    streams = {s["topic"]: s for s in data["streams"]}
    assert streams["/device_0/sensor_0/Depth_0/image/data"]["count"] == 2
    assert len(streams) == 70


def test_cli_convert(tmp_path, scene):
    src = tmp_path / "rec.mcap"
    write_recording(src, layout="realsense-ros2", frames=scene.make_frames(3), progress=False)
    dst = tmp_path / "out.mcap"
    args = ["convert", str(src), "-o", str(dst), "--stride", "2", "--quiet"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    assert "2 clouds on /camera/camera/depth/points" in result.output
    assert len([m for m in read_mcap(dst) if m[0].endswith("/points")]) == 2
    result = CliRunner().invoke(main, [*args, "--start", "0.05", "--force"])
    assert result.exit_code == 0, result.output
    assert "1 clouds" in result.output


def test_cli_info_synthetic(tmp_path, scene):
    src = tmp_path / "rec.db3"
    frames = scene.make_frames(4)
    write_recording(src, layout="sdk-db3", frames=frames, progress=False)
    result = CliRunner().invoke(main, ["info", "--json", str(src)])
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert data["layout"] == "sdk-db3" and data["resolution"] == [64, 48]
    assert data["intrinsics"]["fx"] == pytest.approx(frames[0].intrinsics.fx)
    assert data["depth_scale"] == pytest.approx(0.001) and data["ground_truth"]
    assert (data["first_stamp_ns"], data["last_stamp_ns"]) == (
        frames[0].stamp_ns,
        frames[-1].stamp_ns,
    )
    streams = {s["topic"]: s for s in data["streams"]}
    depth = streams["/device_0/sensor_0/Depth_0/image/data"]
    assert depth["count"] == 4 and depth["rate_hz"] == pytest.approx(30.0, rel=1e-3)
    assert streams["/device_0/sensor_0/Depth_0/info/camera_info"]["type"] == "std_msgs/msg/String"
    text = CliRunner().invoke(main, ["info", str(src)]).output
    assert "sdk-db3" in text and "/device_0/sensor_0/option/Depth_Units/value" in text


@pytest.mark.parametrize("compression", ["lz4", "zstd", "none"])
def test_output_is_byte_identical_whatever_the_parallelism(tmp_path, scene, compression):
    """Clouds built and chunks compressed on 0, 1 or 3 threads: the same file, byte for byte."""
    src = tmp_path / "rec.bag"
    write_recording(src, layout="sdk-bag-249", frames=scene.make_frames(5), progress=False)
    outs = []
    for workers in (0, 1, 3):
        dst = tmp_path / f"out{workers}.mcap"
        convert_recording(
            src=src, dst=dst, progress=False, workers=workers, compression=compression
        )
        outs.append(dst.read_bytes())
    assert outs[0] == outs[1] == outs[2]
    messages = read_mcap(tmp_path / "out0.mcap")  # CRCs validated
    assert [m[3] for m in messages] == sorted(m[3] for m in messages)  # log-time order
    with (tmp_path / "out0.mcap").open("rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert {c.compression for c in chunks} == {"" if compression == "none" else compression}


def test_cli_convert_compression(tmp_path, scene):
    src = tmp_path / "rec.bag"
    write_recording(src, layout="realsense-ros1", frames=scene.make_frames(2), progress=False)
    sizes = {}
    for compression in ("zstd", "none"):
        dst = tmp_path / f"{compression}.mcap"
        args = ["convert", str(src), "-o", str(dst), "--compression", compression, "--quiet"]
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 0, result.output
        assert len([m for m in read_mcap(dst) if m[0].endswith("/points")]) == 2
        sizes[compression] = dst.stat().st_size
    assert sizes["zstd"] < sizes["none"]
    result = CliRunner().invoke(main, ["convert", str(src), "-o", str(tmp_path / "x.mcap"),
                                       "--compression", "gzip"])  # fmt: skip
    assert result.exit_code == 2 and "gzip" in result.output
