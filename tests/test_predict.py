"""CLI: train (tiny --max-steps), eval, predict on real files (.ply of 20,000 points, .npy)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from afford_logs.cli.main import main
from afford_logs.data.datasets import generate_dataset


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    data = tmp_path_factory.mktemp("clidata")
    generate_dataset(data, shapes=30, seed=2, points=512, views=1, progress=False)
    ck = data / "student.pt"
    log = data / "log.jsonl"
    res = CliRunner().invoke(
        main,
        [
            "train",
            "student",
            "--data",
            str(data),
            "--out",
            str(ck),
            "--epochs",
            "1",
            "--max-steps",
            "1",
            "--log",
            str(log),
        ],
    )
    assert res.exit_code == 0, res.output
    assert "best val mIoU" in res.output and ck.is_file() and log.read_text().strip()
    return data, ck


def test_cli_train_refuses_clashing_options(tmp_path: Path) -> None:
    args = ["train", "baseline", "--data", str(tmp_path), "--out", str(tmp_path / "b.pt")]
    res = CliRunner().invoke(main, [*args, "--tpc"])
    assert res.exit_code == 1 and res.output.startswith("error: the baseline is OpenAD")
    assert "Traceback" not in res.output and not (tmp_path / "b.pt").exists()


def test_cli_eval_json_and_table(trained: tuple[Path, Path]) -> None:
    data, ck = trained
    res = CliRunner().invoke(
        main,
        ["eval", str(ck), "--data", str(data), "--split", "test", "--labels", "synonyms", "--json"],
    )
    assert res.exit_code == 0, res.output
    report = json.loads(res.output[res.output.index("{") :])
    assert report["label_set"] == "synonyms" and 0.0 <= report["mIoU"] <= 1.0
    res = CliRunner().invoke(main, ["eval", str(ck), "--data", str(data), "--labels", "held-out"])
    assert res.exit_code == 0 and "mIoU" in res.output and "held-out classes" in res.output
    res = CliRunner().invoke(main, ["eval", "shipped", "--data", str(data), "--json"])
    assert res.exit_code == 0, res.output
    report = json.loads(res.output[res.output.index("{") :])
    assert report["checkpoint"] == "student_minilm.pt"


def _sphere_ply(path: Path, n: int, scale: float = 0.3) -> np.ndarray:
    import open3d as o3d

    rng = np.random.default_rng(0)
    pts = rng.normal(size=(n, 3))
    pts = scale * pts / np.linalg.norm(pts, axis=1, keepdims=True) + [1.0, -2.0, 0.5]
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    assert o3d.io.write_point_cloud(str(path), cloud)
    return pts


def test_cli_predict_ply_labels_every_point(trained: tuple[Path, Path], tmp_path: Path) -> None:
    import open3d as o3d

    _, ck = trained
    src = tmp_path / "object.ply"
    _sphere_ply(src, 20_000)
    out = tmp_path / "pred.npz"
    res = CliRunner().invoke(
        main,
        ["predict", str(src), "-o", str(out), "--model", str(ck), "--labels", "grasp, pour into"],
    )
    assert res.exit_code == 0, res.output
    assert "grasp" in res.output and "%" in res.output
    z = np.load(out)
    assert list(z["labels"]) == ["grasp", "pour into", "none"]
    assert z["label_ids"].shape == (20_000,) and z["scores"].shape == (20_000, 3)
    assert z["label_ids"].min() >= 0 and z["label_ids"].max() < 3
    np.testing.assert_allclose(z["scores"].sum(1), 1.0, atol=1e-4)
    ply = tmp_path / "pred.ply"
    res = CliRunner().invoke(main, ["predict", str(src), "-o", str(ply), "--model", str(ck)])
    assert res.exit_code == 0, res.output
    back = o3d.io.read_point_cloud(str(ply))
    assert len(back.points) == 20_000 and back.has_colors()
    res = CliRunner().invoke(main, ["predict", str(src), "-o", str(ply), "--model", str(ck)])
    assert res.exit_code == 1 and "--force" in res.output  # never overwrites silently


def test_cli_predict_pcd(trained: tuple[Path, Path], tmp_path: Path) -> None:
    _, ck = trained
    src = tmp_path / "object.pcd"
    _sphere_ply(src, 3000, scale=50.0)  # open3d picks the format from the suffix
    out = tmp_path / "pcd.npz"
    res = CliRunner().invoke(main, ["predict", str(src), "-o", str(out), "--model", str(ck)])
    assert res.exit_code == 0, res.output
    assert np.load(out)["label_ids"].shape == (3000,)


def test_cli_predict_npy_any_scale(trained: tuple[Path, Path], tmp_path: Path) -> None:
    _, ck = trained
    src = tmp_path / "small.npy"
    np.save(src, (np.random.default_rng(1).random((700, 3)) * 500.0).astype(np.float64))
    out = tmp_path / "small.npz"
    res = CliRunner().invoke(main, ["predict", str(src), "-o", str(out), "--model", str(ck)])
    assert res.exit_code == 0, res.output
    assert np.load(out)["label_ids"].shape == (700,)


@pytest.mark.parametrize(
    "name, content",
    [
        ("notes.ply", b"this is not a point cloud\n"),
        ("notes.npy", b"\x00\x01garbage"),
        ("notes.txt", b"1 2 3\n"),
    ],
)
def test_cli_predict_not_a_cloud_is_one_line_error(
    trained: tuple[Path, Path], tmp_path: Path, name: str, content: bytes
) -> None:
    _, ck = trained
    src = tmp_path / name
    src.write_bytes(content)
    out = tmp_path / "x.npz"
    res = CliRunner().invoke(main, ["predict", str(src), "-o", str(out), "--model", str(ck)])
    assert res.exit_code == 1
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and name in lines[0]
    assert not out.exists()


def test_cli_predict_without_default_model_is_clear(tmp_path: Path) -> None:
    from afford_logs.model.predictor import default_checkpoint_path

    if default_checkpoint_path().is_file():
        pytest.skip("a default checkpoint is shipped")
    src = tmp_path / "c.npy"
    np.save(src, np.random.default_rng(2).random((100, 3)))
    res = CliRunner().invoke(main, ["predict", str(src), "-o", str(tmp_path / "o.npz")])
    assert res.exit_code == 1 and "--model" in res.output


def test_cli_predict_up_turns_the_cloud_z_up(trained: tuple[Path, Path], tmp_path: Path) -> None:
    """A z-up object turned into a camera's optical frame (y down) and given --up 0,-1,0 is
    answered as the z-up original with the default --up; without it, not."""
    from afford_logs.data.shapes import make_shape, sample_full
    from afford_logs.geometry.frame import object_rotation

    _, ck = trained
    rng = np.random.default_rng(4)
    z_up = sample_full(make_shape("mug", rng), n=3000, rng=rng)["coordinate"]
    R = object_rotation(up=(0.0, -1.0, 0.0))  # object frame -> camera frame, as infer builds it
    cam = (z_up.astype(np.float64) @ R.T + [0.1, 0.2, 1.1]).astype(np.float32)
    np.save(tmp_path / "z_up.npy", z_up)
    np.save(tmp_path / "cam.npy", cam)
    runs = {
        "ref": ["z_up.npy"],
        "up": ["cam.npy", "--up", "0,-1,0"],
        "plain": ["cam.npy"],
    }
    scores = {}
    for name, args in runs.items():
        out = tmp_path / f"{name}.npz"
        res = CliRunner().invoke(
            main,
            ["predict", str(tmp_path / args[0]), "-o", str(out), "--model", str(ck), *args[1:]],
        )
        assert res.exit_code == 0, res.output
        scores[name] = np.load(out)["scores"]
    # the FPS sample of a turned cloud differs a little (its KD-line buckets follow the axes)
    up_diff = float(np.abs(scores["up"] - scores["ref"]).mean())
    plain_diff = float(np.abs(scores["plain"] - scores["ref"]).mean())
    assert up_diff < 0.2 * plain_diff, (up_diff, plain_diff)
    res = CliRunner().invoke(
        main, ["predict", str(tmp_path / "cam.npy"), "-o", str(tmp_path / "bad.npz"), "--up", "0,0"]
    )
    assert (
        res.exit_code == 1 and res.output.startswith("error: --up") and res.output.count("\n") == 1
    )
