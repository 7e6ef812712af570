"""Scan-domain data: crops of rendered scenes cut by infer's own cropper, labelled from ground truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from afford_logs.data.scan import (
    DISTANCE_M,
    ELEVATION_DEG,
    ScanConfig,
    generate_scan_dataset,
    robot_views,
    scan_scene,
    scene_seed,
)
from afford_logs.labels import AFFORDANCES, NONE_ID

SMALL = {"views": 2, "points": 512, "width": 320, "height": 240}


@pytest.fixture(scope="module")
def scan_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("scan")
    summary = generate_scan_dataset(out, scenes=3, seed=4, progress=False, **SMALL)
    return out, summary


def test_scan_dataset_files_counts_and_records(scan_dir: tuple[Path, dict]) -> None:
    from afford_logs.data.datasets import load_split, read_records
    from afford_logs.data.shapes import category_affordances

    out, summary = scan_dir
    assert summary["views"] == 6 and summary["crops"] == summary["records"] + summary["background"]
    assert summary["records"] >= 6  # 2-5 objects per scene, most crops are objects
    assert json.loads((out / "synth_scan.json").read_text())["records"] == summary["records"]
    assert sum(v for k, v in summary.items() if k.startswith("up_")) == summary["records"]
    seen: dict[str, str] = {}
    total = 0
    for split in ("train", "val", "test"):
        records = read_records(out / f"partial_view_{split}_data.pkl")
        assert len(records) == summary["files"][f"partial_view_{split}_data.pkl"]
        total += len(records)
        for rec in records:
            _, seed, obj, view = rec["shape_id"].split("_")
            assert int(seed) in {scene_seed(4, i) for i in range(3)}
            assert seen.setdefault(seed, split) == split  # a scene is in one split only
            allowed = {AFFORDANCES.index(a) for a in category_affordances(rec["semantic class"])}
            (cloud,) = rec["partial"].values()
            assert cloud["coordinate"].shape == (512, 3)
            assert set(np.unique(cloud["label"])) <= allowed | {NONE_ID}
        if records:
            arrays = load_split(out, split=split, task="partial")
            assert arrays.points.shape == (len(records), 512, 3)
    assert total == summary["records"]
    assert len({s for s in seen.values()}) >= 2  # three scenes spread over the splits


def test_scan_crops_are_infers_crops_with_ground_truth_labels() -> None:
    """Scene 0 rendered again and cropped by FrameCropper gives exactly the records' points,
    and their labels are the ground truth of the crops' pixels."""
    from afford_logs.data.scenes import SceneConfig, build_scene
    from afford_logs.geometry.crops import FrameCropper, sample_labels

    cfg = ScanConfig(scenes=1, seed=9, **SMALL)
    records, counts = scan_scene(cfg, 0)
    assert counts["records"] == len(records) >= 1
    seed = scene_seed(9, 0)
    rng = np.random.default_rng([seed, 0x5CA7])
    objects = int(rng.integers(2, 6))
    scene = build_scene(SceneConfig(frames=2, objects=objects, seed=seed, width=320, height=240))
    scene.set_poses(robot_views(scene, rng, 2))
    by_id = {r["shape_id"]: r["partial"][0] for r in records}
    matched = 0
    for view in range(2):
        frame = scene.render(view, color=False).frame
        _, pixel_index, crops = FrameCropper(num_points=512).crops(frame)
        for crop in crops:
            k = int(
                np.bincount(
                    frame.ground_truth.object_ids.reshape(-1)[pixel_index[crop.rows]]
                ).argmax()
            )
            rec = by_id.get(f"scan_{seed}_o{k}_v{view}")
            if rec is None or not np.array_equal(rec["coordinate"], crop.normalised):
                continue
            matched += 1
            want = sample_labels(crop, pixel_index=pixel_index, ground_truth=frame.ground_truth)
            np.testing.assert_array_equal(rec["label"], want)
            assert crop.up_source == "support_plane"
    assert matched == len(records)


def test_robot_views_elevation_distance_and_clearance() -> None:
    from afford_logs.data.scenes import SceneConfig, build_scene

    scene = build_scene(SceneConfig(frames=1, objects=3, seed=11, width=160, height=120))
    poses = robot_views(scene, np.random.default_rng(0), 40)
    eyes = poses[:, :3, 3]
    targets = np.array([o.T_world_object[:3, 3] for o in scene.objects])
    assert (scene.surface_distance(eyes.astype(np.float32)) >= 0.25).all()
    # distance to the nearest object and the elevation above it, within the robot's ranges
    look = poses[:, :3, 2]  # optical axes
    down = np.degrees(np.arcsin(-look[:, 2]))
    assert down.min() >= ELEVATION_DEG[0] - 1 and down.max() <= ELEVATION_DEG[1] + 1
    # each looks at a point 20-60 % up an object, 0.4-1.5 m away
    tall = max(float(o.shape.extent[2]) for o in scene.objects)
    near = np.linalg.norm(eyes[:, None] - targets[None], axis=2).min(axis=1)
    assert near.max() <= DISTANCE_M[1] + tall and near.min() >= DISTANCE_M[0] - 0.6 * tall
    assert near.max() - near.min() > 0.5


def test_cli_synth_dataset_scan_prints_counts(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from afford_logs.cli.main import main

    res = CliRunner().invoke(
        main,
        ["synth", "dataset", str(tmp_path / "s"), "--task", "scan", "--scenes", "1", "--views",
         "1", "--points", "256"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "1 scenes x 1 views" in res.output and "records" in res.output
    assert "object frame up from: support_plane" in res.output
    assert (tmp_path / "s" / "partial_view_train_data.pkl").is_file()
    again = CliRunner().invoke(main, ["synth", "dataset", str(tmp_path / "s"), "--task", "scan"])
    assert again.exit_code == 1 and "--force" in again.output
