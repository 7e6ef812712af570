"""Damaged and strange inputs: one clear error naming the file (and recover), never a traceback.

Each case here was a traceback, a hang or garbage before issue 16: an lz4 chunk that does not
decompress, a malformed SQLite file, corrupt schema text in an MCAP, a damaged afford-logs
metadata record, a ROS 2 copy of an SDK bag (rosbags-convert), a FIFO or /dev/zero named .bag.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner
from fuzzing import deadline, read_recording

from afford_logs.cli.main import main
from afford_logs.errors import AffordLogsError, RecordingError
from afford_logs.io import mcap_in
from afford_logs.io.bags import open_recording


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Tiny recordings: realsense-ros1 bag, ros2 .db3, the bag's convert output."""
    from afford_logs.convert import convert_recording
    from afford_logs.data.scenes import synth_recording

    folder = tmp_path_factory.mktemp("damaged")
    out = {}
    for name, layout in (("ros1.bag", "realsense-ros1"), ("ros2.db3", "realsense-ros2")):
        out[name] = folder / name
        synth_recording(
            out[name], layout=layout, frames=2, objects=1, seed=2, progress=False,
            width=64, height=48,
        )  # fmt: skip
    out["convert.mcap"] = folder / "convert.mcap"
    convert_recording(src=out["ros1.bag"], dst=out["convert.mcap"], progress=False)
    return out


def one_line_error(args: list[str], *needles: str) -> str:
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 1, res.output
    assert not isinstance(res.exception, Exception) or isinstance(res.exception, SystemExit)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert "unexpected" not in lines[0]
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def test_lz4_chunk_that_does_not_decompress(real_bag: Path, tmp_path: Path) -> None:
    """The SDK bag's chunks are lz4: a flipped byte inside one was a RuntimeError."""
    data = bytearray(real_bag.read_bytes())
    at = len(data) // 2
    data[at : at + 4] = b"\xff\xff\xff\x7f"
    broken = tmp_path / "flipped.bag"
    broken.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match="afford-logs recover"):
        read_recording(broken)
    one_line_error(["info", str(broken)], "flipped.bag", "recover")


def test_malformed_sqlite_and_cut_files(small: dict[str, Path], tmp_path: Path) -> None:
    db3 = small["ros2.db3"].read_bytes()
    broken = tmp_path / "flipped.db3"
    data = bytearray(db3)
    for at in range(4096, len(data), 4096):  # every page header
        data[at] = 0x42
    broken.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match="recover"):
        read_recording(broken)
    for name in ("ros1.bag", "ros2.db3", "convert.mcap"):
        cut = tmp_path / f"cut-{name}"
        cut.write_bytes(small[name].read_bytes()[: small[name].stat().st_size * 2 // 3])
        one_line_error(["info", str(cut)], cut.name, "afford-logs recover")
        one_line_error(["convert", str(cut), "-o", str(tmp_path / "o.mcap"), "--quiet"], "recover")


def test_mcap_with_corrupt_schema_text_and_metadata(small: dict[str, Path], tmp_path: Path) -> None:
    data = small["convert.mcap"].read_bytes()
    # the PointCloud2 schema text, in the file's summary and first chunk (lz4: find it raw)
    at = data.find(b"PointField[] fields")
    broken = tmp_path / "schema.mcap"
    if at >= 0:
        spoiled = data[:at] + b"PointField[ = ====" + data[at + 18 :]
        broken.write_bytes(spoiled)
        with pytest.raises(AffordLogsError):
            for _ in mcap_in.read_messages(broken, decode={"sensor_msgs/msg/PointCloud2"}):
                pass
    # the afford-logs metadata record's JSON (was an unguarded json.loads)
    at = data.find(b'"depth_topic"')
    spoiled = data[:at] + b'"depth_topic\x01' + data[at + 13 :]
    (tmp_path / "meta.mcap").write_bytes(spoiled)
    with pytest.raises(AffordLogsError):
        read_recording(tmp_path / "meta.mcap")


def test_fifo_and_dev_zero_are_refused_at_once(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.bag"
    os.mkfifo(fifo)
    zero = tmp_path / "zero.bag"
    zero.symlink_to("/dev/zero")
    with deadline(20):
        for path in (fifo, zero):
            for args in (
                ["info", str(path)],
                ["convert", str(path), "-o", str(tmp_path / "o.mcap"), "--quiet"],
                ["export", str(path), str(tmp_path / "ds"), "--quiet"],
            ):
                one_line_error(args, path.name, "not a regular file")
        with pytest.raises(RecordingError, match="FIFO"):
            mcap_in.list_channels(tmp_path / "pipe.bag")
    assert not (tmp_path / "o.mcap").exists() and not (tmp_path / "ds").exists()


def test_ros2_copy_of_the_sdk_bag_is_read(real_bag: Path, tmp_path: Path) -> None:
    """rosbags-convert keeps the SDK topic names with real CameraInfo types: was AttributeError."""
    tool = Path(sys.executable).with_name("rosbags-convert")
    if not tool.is_file():
        pytest.skip("rosbags-convert is not installed next to this Python")
    copy = tmp_path / "sdk-ros2"
    subprocess.run([str(tool), "--src", str(real_bag), "--dst", str(copy)], check=True)
    with open_recording(real_bag) as rec:
        want = rec.info()
    with open_recording(copy) as rec:
        got = rec.info()
        frames = list(rec.depth_frames())
    assert got["intrinsics"] == want["intrinsics"] and got["depth_scale"] == want["depth_scale"]
    assert got["depth_frames"] == want["depth_frames"] == len(frames) == 2
    assert frames[0].color is not None
    res = CliRunner().invoke(
        main, ["convert", str(copy), "-o", str(tmp_path / "copy.mcap"), "--quiet"]
    )
    assert res.exit_code == 0, res.output


def test_topic_names_of_one_layout_with_types_of_another(tmp_path: Path) -> None:
    """Depth topic names with a non-image type: a clear LayoutError, not an AttributeError."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    path = tmp_path / "odd.bag"
    with Writer(path) as writer:
        conn = writer.add_connection(
            "/camera/depth/image_rect_raw", "std_msgs/msg/String", typestore=store
        )
        msg = store.types["std_msgs/msg/String"](data="not an image")
        writer.write(conn, 1, store.serialize_ros1(msg, "std_msgs/msg/String"))
    one_line_error(["info", str(path)], "/camera/depth/image_rect_raw", "not sensor_msgs/Image")


def test_view_and_eval_recording_check_chunk_crcs(small: dict[str, Path], tmp_path: Path) -> None:
    """A flipped byte in an uncompressed chunk decodes fine: only its CRC tells (was unchecked)."""
    from mcap.reader import make_reader

    from afford_logs.convert import convert_recording
    from afford_logs.infer import infer_recording

    plain = tmp_path / "plain.mcap"
    convert_recording(src=small["ros1.bag"], dst=plain, progress=False, compression="none")
    inferred = tmp_path / "inferred.mcap"
    infer_recording(src=small["ros1.bag"], dst=inferred, labels="grasp", progress=False)
    for path, args in (
        (plain, ["view", "{}", "--save", str(tmp_path / "v.rrd")]),
        (inferred, ["eval-recording", "{}"]),
    ):
        with path.open("rb") as f:
            chunk = make_reader(f).get_summary().chunk_indexes[0]
        data = bytearray(path.read_bytes())
        at = chunk.chunk_start_offset + chunk.chunk_length - 16  # inside the records
        data[at] ^= 0x01
        broken = tmp_path / f"flipped-{path.name}"
        broken.write_bytes(bytes(data))
        res = CliRunner().invoke(main, [a.format(broken) for a in args])
        lines = [ln.rsplit("\r", 1)[-1].strip() for ln in res.stderr.splitlines()]
        lines = [ln for ln in lines if ln and not ln.startswith("view:")]  # progress bars
        assert res.exit_code == 1 and len(lines) == 1, res.stderr
        assert lines[0].startswith("error: ") and broken.name in lines[0]
        assert "crc" in lines[0].lower() or "damaged" in lines[0], lines[0]
    assert not (tmp_path / "v.rrd").exists()
