"""The command line at its edges: unexpected errors, option values, outputs that are not ours,
full disks, predict rows and label field names. Each test stands for a defect of issue 16.
"""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from afford_logs.cli.main import main


def run(*args: str) -> tuple[int, str, str]:
    res = CliRunner().invoke(main, list(args))
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        raise res.exception
    return res.exit_code, res.stdout, res.stderr


def one_error_line(stderr: str) -> str:
    lines = [ln.rsplit("\r", 1)[-1].strip() for ln in stderr.split("\n")]
    lines = [ln for ln in lines if ln]
    assert lines and lines[-1].startswith("error: "), stderr
    assert sum(ln.startswith("error") for ln in lines) == 1 and "Traceback" not in stderr
    return lines[-1]


@pytest.fixture(scope="module")
def rec(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from afford_logs.convert import convert_recording
    from afford_logs.data.scenes import synth_recording

    folder = tmp_path_factory.mktemp("edges")
    bag, rosbag2 = folder / "r.bag", folder / "r2"
    for path, layout in ((bag, "realsense-ros1"), (rosbag2, "realsense-ros2")):
        synth_recording(
            path, layout=layout, frames=2, objects=1, seed=2, progress=False, width=64, height=48
        )
    convert_recording(src=bag, dst=folder / "r.mcap", progress=False)
    return {"bag": bag, "rosbag2": rosbag2, "mcap": folder / "r.mcap"}


# ---------------------------------------------------------------- unexpected errors


def test_unexpected_error_is_one_line_and_debug_shows_it(
    rec: dict[str, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    import afford_logs.io.bags as bags

    def broken(*args: object, **kwargs: object) -> None:
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(bags, "open_recording", broken)
    code, _, err = run("info", str(rec["bag"]))
    line = one_error_line(err)
    assert code == 1 and "ZeroDivisionError: a bug" in line and "--debug" in line
    with pytest.raises(ZeroDivisionError):
        run("--debug", "info", str(rec["bag"]))


# ---------------------------------------------------------------- option values


@pytest.mark.parametrize(
    "args",
    [
        ["convert", "{bag}", "-o", "{out}/x.mcap", "--start", "nan"],
        ["convert", "{bag}", "-o", "{out}/x.mcap", "--start", "inf"],
        ["convert", "{bag}", "-o", "{out}/x.mcap", "--end", "-inf"],
        ["convert", "{bag}", "-o", "{out}/x.mcap", "--voxel", "nan"],
        ["convert", "{bag}", "-o", "{out}/x.mcap", "--intrinsics", "nan,390,320,240"],
        ["convert", "{bag}", "-o", "{out}/x.mcap", "--intrinsics", "390,390,inf,240"],
        ["eval-recording", "{mcap}", "--iou", "nan"],
        ["view", "{mcap}", "--serve", "--web-port", "99999"],
        ["view", "{mcap}", "--serve", "--grpc-port", "0"],
        ["synth", "recording", "{out}/s.bag", "--seed", "-1"],
        ["train", "student", "--data", "{out}", "--out", "{out}/m.pt", "--lr", "nan"],
    ],
)
def test_bad_number_is_refused_before_anything_runs(
    rec: dict[str, Path], tmp_path: Path, args: list[str]
) -> None:
    filled = [a.format(bag=rec["bag"], mcap=rec["mcap"], out=tmp_path) for a in args]
    code, _, err = run(*filled)
    assert code == 2 and "Invalid value" in err and "Traceback" not in err, err
    assert list(tmp_path.iterdir()) == []


def test_out_of_range_values_of_the_library(tmp_path: Path) -> None:
    code, _, err = run("synth", "recording", str(tmp_path / "s.bag"), "--size", "100000x100000")
    assert code == 1 and "too large" in one_error_line(err)
    from afford_logs.errors import ConfigError

    with pytest.raises(ConfigError):
        from afford_logs.convert import convert_recording

        convert_recording(src=tmp_path / "none.bag", dst=tmp_path / "x.mcap", voxel_m=float("nan"))
    with pytest.raises(ConfigError):
        from afford_logs.evaluate_recording import evaluate_recording

        evaluate_recording(src=tmp_path / "none.mcap", iou_threshold=float("nan"))
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- outputs that are not ours


def test_force_never_deletes_a_folder(rec: dict[str, Path], tmp_path: Path) -> None:
    for name in ("x.mcap", "y.bag", "z"):
        folder = tmp_path / name
        (folder / "keep").mkdir(parents=True)
        (folder / "keep" / "data.txt").write_text("precious")
    for args in (
        ["convert", str(rec["bag"]), "-o", str(tmp_path / "x.mcap"), "--force", "--quiet"],
        ["synth", "recording", str(tmp_path / "y.bag"), "--frames", "1", "--force"],
        ["synth", "recording", str(tmp_path / "z"), "--layout", "realsense-ros2", "--frames",
         "1", "--force"],
    ):  # fmt: skip
        code, _, err = run(*args)
        assert code == 1 and "never a folder" in one_error_line(err)
    for name in ("x.mcap", "y.bag", "z"):
        assert (tmp_path / name / "keep" / "data.txt").read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.mcap", "y.bag", "z"]


def test_no_command_writes_into_its_input_folder(rec: dict[str, Path]) -> None:
    folder = rec["rosbag2"]
    before = sorted(p.name for p in folder.iterdir())
    for out in (folder, folder / "sub"):
        code, _, err = run("export", str(folder), str(out), "--quiet")
        assert code == 1 and "input" in one_error_line(err)
    code, _, err = run("convert", str(folder), "-o", str(folder / "x.mcap"), "--quiet")
    assert code == 1 and "inside the input folder" in one_error_line(err)
    assert sorted(p.name for p in folder.iterdir()) == before


@pytest.fixture
def full_disk(tmp_path: Path) -> Iterator[Path]:
    """A 256 KiB tmpfs (root only); the test is skipped where mounting is not allowed."""
    mount = tmp_path / "full"
    mount.mkdir()
    try:
        subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mount)],
            check=True,
            capture_output=True,
        )
    except (OSError, subprocess.CalledProcessError) as err:
        pytest.skip(f"cannot mount a small tmpfs here: {err}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False, capture_output=True)


def test_full_disk_is_a_clean_error_and_leaves_nothing(
    rec: dict[str, Path], full_disk: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import afford_logs.viz.logger as logger

    # Rerun's file writer may stall instead of failing on a full disk: give up sooner here
    monkeypatch.setattr(logger, "FLUSH_STALL_S", 2.0)
    monkeypatch.setattr(logger, "DISCONNECT_S", 1.0)
    cases = [
        ["convert", str(rec["bag"]), "-o", str(full_disk / "x.mcap"), "--quiet"],
        ["synth", "recording", str(full_disk / "s.db3"), "--layout", "realsense-ros2",
         "--frames", "4", "--size", "160x120"],
        ["synth", "recording", str(full_disk / "s"), "--layout", "realsense-ros2", "--frames",
         "4", "--size", "160x120"],
        ["view", str(rec["mcap"]), "--save", str(full_disk / "x.rrd")],
    ]  # fmt: skip
    filler = full_disk.parent / "filler"  # leaves 12 KiB: less than any of the outputs
    import shutil

    for args in cases:
        free = shutil.disk_usage(full_disk).free
        with (full_disk / filler.name).open("wb") as f:
            f.write(bytes(max(0, free - 12 * 1024)))
        code, _, err = run(*args)
        line = one_error_line(err)
        assert code == 1 and "no space left" in line, line
        assert [p.name for p in full_disk.iterdir()] == [filler.name], args
        (full_disk / filler.name).unlink()


# ---------------------------------------------------------------- values in the data


def test_predict_keeps_one_row_per_input_row(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    points = rng.random((400, 3)).astype(np.float32)
    points[[5, 17]] = np.nan
    points[30, 2] = np.inf
    np.save(tmp_path / "cloud.npy", points)
    code, out, err = run("predict", str(tmp_path / "cloud.npy"), "-o", str(tmp_path / "p.npz"))
    assert code == 0, err
    assert "3 with a non-finite coordinate" in out
    result = np.load(tmp_path / "p.npz")
    labels = list(result["labels"])
    assert result["label_ids"].shape == (400,) and result["scores"].shape == (400, len(labels))
    for row in (5, 17, 30):
        assert labels[result["label_ids"][row]] == "none" and not result["scores"][row].any()
    assert np.allclose(np.delete(result["scores"], [5, 17, 30], axis=0).sum(axis=1), 1, atol=1e-4)


def test_labels_that_cannot_be_field_names(rec: dict[str, Path], tmp_path: Path) -> None:
    from afford_logs.io.afford_msgs import FRAME_MSGTYPE, POINTS_MSGTYPE, label_field_names
    from afford_logs.io.mcap_in import read_messages

    names = label_field_names(["把手", "café", "グラスプ", "把手 2", "grasp"])
    assert names[1] == "cafe" and names[4] == "grasp"
    assert len(set(names)) == 5 and all(n.isascii() and n.isidentifier() for n in names)
    assert names == label_field_names(["把手", "café", "グラスプ", "把手 2", "grasp"])
    out = tmp_path / "labels.mcap"
    code, _, err = run(
        "infer", str(rec["bag"]), "-o", str(out), "--labels", "把手, café", "--quiet"
    )
    assert code == 0, err
    frames = list(read_messages(out, decode={FRAME_MSGTYPE, POINTS_MSGTYPE}))
    frame = next(m.msg for m in frames if m.msgtype == FRAME_MSGTYPE)
    assert list(frame.labels) == ["把手", "café", "none"]
    assert list(frame.label_fields) == label_field_names(["把手", "café", "none"])
    cloud = next(m.msg for m in frames if m.msgtype == POINTS_MSGTYPE)
    assert set(frame.label_fields) <= {f.name for f in cloud.fields}
