"""export: object crops of a recording (or of its MCAP) as OpenAD partial-view records."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from afford_logs.errors import OutputError
from afford_logs.export import export_recording
from afford_logs.labels import NONE_ID


@pytest.fixture(scope="module")
def small_bag(synth_bag: Callable[..., Path]) -> Path:
    return synth_bag("export", name="small.bag", frames=2, objects=2, seed=4, width=320, height=240)


def test_export_writes_openad_partial_records(small_bag: Path, tmp_path: Path) -> None:
    from afford_logs.data.datasets import load_split, read_records
    from afford_logs.io.bags import open_recording

    res = export_recording(src=small_bag, out_dir=tmp_path / "ds", progress=False)
    assert res["frames"] == 2 and res["objects"] >= 1
    assert res["labelled_views"] == res["views"]  # a synthetic recording: ground truth
    records = read_records(tmp_path / "ds" / "partial_view_train_data.pkl")
    assert len(records) == res["objects"]
    views = sum(len(r["partial"]) for r in records)
    assert views == res["views"]
    labels_of: dict[tuple[str, str], np.ndarray] = {}
    for rec in records:
        assert rec["shape_id"].startswith("small/obj") and rec["semantic class"] == "unknown"
        for key, view in rec["partial"].items():
            coord, label = view["coordinate"], view["label"]
            assert coord.shape == (2048, 3) and label.shape == (2048,)
            assert np.allclose(coord.mean(axis=0), 0, atol=1e-4)
            assert np.isclose(np.linalg.norm(coord, axis=1).max(), 1.0, atol=1e-4)
            labels_of[(rec["shape_id"], key)] = label
    arrays = load_split(tmp_path / "ds", split="train", task="partial")
    assert arrays.points.shape == (views, 2048, 3)

    # the index maps every view back to its frame and to pixels of one ground-truth object,
    # and every point's label is the ground truth of its pixel (acceptance, issue 11)
    index = json.loads((tmp_path / "ds" / "export_index.json").read_text())
    assert len(index["views"]) == views
    with open_recording(small_bag) as rec:
        gt = {f.index: f.ground_truth for f in rec.depth_frames()}
    found: dict[int, set[int]] = {k: set() for k in gt}
    for v in index["views"]:
        pixels = np.asarray(v["pixel_index"])
        ids = gt[v["frame_index"]].object_ids.reshape(-1)[pixels]
        truth = gt[v["frame_index"]].affordance_ids.reshape(-1)[pixels]
        label = labels_of[(v["shape_id"], v["view"])]
        np.testing.assert_array_equal(label, np.where(ids == 0, NONE_ID, truth))
        major = int(np.bincount(ids).argmax())
        if major > 0 and (ids == major).mean() > 0.9:  # a clean crop of one object
            found[v["frame_index"]].add(major)
            assert len(np.unique(label)) >= 2  # an object's parts, not all none
        assert v["scale"] > 0 and len(v["centroid"]) == 3
        assert v["up_source"] == "support_plane"
        R = np.asarray(v["R_cam_object"])
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-6)
    assert all(ids == {1, 2} for ids in found.values()), found  # both objects, both frames


def test_export_from_a_converted_mcap_and_output_rules(small_bag: Path, tmp_path: Path) -> None:
    from afford_logs.convert import convert_recording

    mcap = tmp_path / "small.mcap"
    convert_recording(src=small_bag, dst=mcap, progress=False)
    first = export_recording(src=small_bag, out_dir=tmp_path / "a", progress=False)
    again = export_recording(src=mcap, out_dir=tmp_path / "b", progress=False)
    assert (first["objects"], first["views"]) == (again["objects"], again["views"])
    with pytest.raises(OutputError) as err:
        export_recording(src=small_bag, out_dir=tmp_path / "a", progress=False)
    assert "--force" in str(err.value)
    export_recording(src=small_bag, out_dir=tmp_path / "a", force=True, progress=False)


def test_cli_export(small_bag: Path, tmp_path: Path) -> None:
    from afford_logs.cli.main import main

    runner = CliRunner()
    res = runner.invoke(
        main, ["export", str(small_bag), str(tmp_path / "out"), "--split", "val", "--quiet"]
    )
    assert res.exit_code == 0, res.output
    assert (tmp_path / "out" / "partial_view_val_data.pkl").is_file()
    assert "views" in res.output
    res = runner.invoke(main, ["export", str(tmp_path / "missing.bag"), str(tmp_path / "o")])
    assert res.exit_code == 1 and res.output.startswith("error: ")


def test_export_of_a_recording_without_ground_truth_writes_none(tmp_path: Path) -> None:
    import dataclasses

    from afford_logs.data.datasets import read_records
    from afford_logs.data.scenes import SceneConfig, render_frames
    from afford_logs.io.writers import write_recording

    cfg = SceneConfig(frames=1, objects=2, seed=4, width=320, height=240)
    frames = [dataclasses.replace(f, ground_truth=None) for f in render_frames(cfg)]
    bag = tmp_path / "plain.bag"
    write_recording(bag, layout="realsense-ros1", frames=frames, progress=False)
    res = export_recording(src=bag, out_dir=tmp_path / "ds", progress=False)
    assert res["views"] >= 1 and res["labelled_views"] == 0
    for rec in read_records(tmp_path / "ds" / "partial_view_train_data.pkl"):
        assert all((v["label"] == NONE_ID).all() for v in rec["partial"].values())
