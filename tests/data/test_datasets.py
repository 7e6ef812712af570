"""OpenAD pkl schema: generation, round trips, AffordanceNet score labels, weights, bad files."""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path

import numpy as np
import pytest

from afford_logs.data.datasets import (
    SPLITS,
    assign_splits,
    canonical_category,
    class_weights,
    generate_dataset,
    load_split,
    make_record,
    read_records,
    write_split,
)
from afford_logs.data.shapes import (
    CATEGORIES,
    FRONT_VIEW_CATEGORIES,
    PART_NAMES,
    SOURCE_CATEGORIES,
)
from afford_logs.errors import ConfigError, DatasetError, OutputError
from afford_logs.labels import AFFORDANCES, NONE_ID


@pytest.fixture(scope="module")
def dataset_500(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """A 500-shape affordance dataset at reduced size (256 points, 1 view) to stay fast."""
    out = tmp_path_factory.mktemp("synth500")
    summary = generate_dataset(out, shapes=500, seed=7, points=256, views=1, progress=False)
    return out, summary


def test_500_shapes_cover_every_affordance(dataset_500: tuple[Path, dict]) -> None:
    out, summary = dataset_500
    assert summary["splits"] == {"train": 350, "val": 50, "test": 100}
    labels = np.concatenate([load_split(out, split=s, task="full").labels.ravel() for s in SPLITS])
    present = set(np.unique(labels).tolist())
    missing = [a for a in AFFORDANCES if AFFORDANCES.index(a) not in present]
    assert missing == []
    for name, frac in summary["label_fractions"].items():
        assert frac == pytest.approx(np.mean(labels == AFFORDANCES.index(name)), abs=1e-9)
    assert set(summary["partial_label_fractions"]) == set(AFFORDANCES)


def test_no_category_is_all_none(dataset_500: tuple[Path, dict]) -> None:
    out, _ = dataset_500
    for task in ("full", "partial"):
        arrays = load_split(out, split="train", task=task)
        labelled = (arrays.labels != NONE_ID).mean(axis=1)  # per cloud
        if task == "full":
            assert (labelled > 0).all()
        cats = np.asarray(arrays.categories)
        if task == "partial":  # a view of a monitor's back shows no screen (--sides any)
            others = ~np.isin(cats, FRONT_VIEW_CATEGORIES)
            assert (labelled[others] > 0).mean() > 0.98 and (labelled > 0).mean() > 0.9
        assert set(cats) == set(CATEGORIES)
        for cat in CATEGORIES:  # seen from behind, half of a dishwasher's views are all none
            least = 0.1 if task == "partial" and cat in FRONT_VIEW_CATEGORIES else 0.2
            assert labelled[cats == cat].mean() > least, (task, cat)


def test_split_files_and_records(dataset_500: tuple[Path, dict]) -> None:
    out, summary = dataset_500
    names = {p.name for p in out.iterdir()}
    for split in SPLITS:
        assert f"full_shape_{split}_data.pkl" in names
        assert f"partial_view_{split}_data.pkl" in names
    assert json.loads((out / "synth_affordance.json").read_text())["shapes"] == 500
    recs = read_records(out / "full_shape_val_data.pkl")
    part = read_records(out / "partial_view_val_data.pkl")
    assert [r["shape_id"] for r in recs] == [r["shape_id"] for r in part]
    ids = [r["shape_id"] for s in SPLITS for r in read_records(out / f"full_shape_{s}_data.pkl")]
    assert len(ids) == len(set(ids)) == 500  # splits are disjoint
    rec = recs[0]
    assert rec["semantic class"] in CATEGORIES
    assert rec["affordance"] and "none" not in rec["affordance"]
    got = {AFFORDANCES[k] for k in np.unique(rec["full_shape"]["label"])} - {"none"}
    assert got <= set(rec["affordance"])
    assert rec["full_shape"]["coordinate"].shape == (256, 3)


def test_load_split_partial_has_one_row_per_view(tmp_path: Path) -> None:
    generate_dataset(tmp_path, shapes=10, seed=1, points=64, views=3, progress=False)
    full = load_split(tmp_path, split="train", task="full")
    part = load_split(tmp_path, split="train", task="partial")
    assert part.points.shape == (3 * len(full.points), 64, 3)
    assert part.shape_ids[:3] == (full.shape_ids[0],) * 3
    assert part.class_names == AFFORDANCES
    assert np.abs(np.linalg.norm(part.points, axis=2).max(axis=1) - 1).max() < 1e-5


def _by_id(folder: Path, prefix: str) -> dict[str, dict]:
    return {
        r["shape_id"]: r for s in SPLITS for r in read_records(folder / f"{prefix}_{s}_data.pkl")
    }


def test_records_do_not_depend_on_count_or_workers(tmp_path: Path) -> None:
    a, pa = make_record(3, seed=3, task="affordance", points=64, views=1)
    b, pb = make_record(3, seed=3, task="affordance", points=64, views=1)
    assert pickle.dumps((a, pa)) == pickle.dumps((b, pb))
    generate_dataset(tmp_path / "one", shapes=6, seed=3, points=64, views=1, progress=False)
    generate_dataset(
        tmp_path / "two", shapes=9, seed=3, points=64, views=1, workers=2, progress=False
    )
    for prefix in ("full_shape", "partial_view"):
        one, two = _by_id(tmp_path / "one", prefix), _by_id(tmp_path / "two", prefix)
        assert len(one) == 6 and len(two) == 9
        for shape_id, rec in one.items():  # shape i is the same in both datasets
            assert pickle.dumps(rec) == pickle.dumps(two[shape_id])
    np.testing.assert_array_equal(
        _by_id(tmp_path / "one", "full_shape")[a["shape_id"]]["full_shape"]["coordinate"],
        a["full_shape"]["coordinate"],
    )


def test_sides_any_changes_only_the_views_of_front_facing_objects() -> None:
    """``sides="any"``: the same shapes and full-shape samples; the partial views of a mug are
    the same, those of a display differ (drawn from every side)."""
    for cat in ("mug", "display"):
        index = CATEGORIES.index(cat)
        front = make_record(index, seed=3, task="affordance", points=64, views=2, sides="front")
        every = make_record(index, seed=3, task="affordance", points=64, views=2)  # any
        assert pickle.dumps(front[0]) == pickle.dumps(every[0])
        same = pickle.dumps(front[1]) == pickle.dumps(every[1])
        assert same == (cat not in FRONT_VIEW_CATEGORIES)


def test_parts_task(tmp_path: Path) -> None:
    summary = generate_dataset(
        tmp_path,
        shapes=2 * len(SOURCE_CATEGORIES),
        seed=0,
        task="parts",
        points=128,
        progress=False,
    )
    assert json.loads((tmp_path / "part_names.json").read_text())["part_names"] == list(PART_NAMES)
    assert set(summary["categories"]) == set(SOURCE_CATEGORIES)
    arrays = load_split(tmp_path, split="train", task="parts")
    assert arrays.class_names == PART_NAMES
    for cat, labels in zip(arrays.categories, arrays.labels, strict=True):
        assert all(PART_NAMES[k].startswith(cat + "/") for k in np.unique(labels))
    (tmp_path / "part_names.json").unlink()
    with pytest.raises(DatasetError, match="part_names.json"):
        load_split(tmp_path, split="train", task="parts")


def test_write_read_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    records = [
        {
            "shape_id": f"s{i}",
            "semantic class": "mug",
            "affordance": ["grasp", "contain"],
            "full_shape": {
                "coordinate": rng.normal(size=(32, 3)).astype(np.float32),
                "label": rng.integers(0, 19, size=32),
            },
        }
        for i in range(3)
    ]
    path = tmp_path / "full_shape_train_data.pkl"
    write_split(path, records)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary left behind
    back = read_records(path)
    assert len(back) == 3
    for a, b in zip(records, back, strict=True):
        assert a["shape_id"] == b["shape_id"] and a["affordance"] == b["affordance"]
        np.testing.assert_array_equal(a["full_shape"]["coordinate"], b["full_shape"]["coordinate"])
        np.testing.assert_array_equal(a["full_shape"]["label"], b["full_shape"]["label"])
    with pytest.raises(OutputError):
        write_split(tmp_path / "missing" / "x.pkl", records)


def test_affordancenet_score_records_give_hard_labels(tmp_path: Path) -> None:
    """3D AffordanceNet stores per-affordance float scores; the documented rule picks the
    highest score when it is >= 0.5, else none; ties go to the earlier class."""
    coord = np.array([[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 3], [1, 1, 1]], np.float64)
    scores = {
        "grasp": np.array([[0.9], [0.2], [0.4], [0.5], [0.0]]),
        "contain": np.array([[0.1], [0.7], [0.45], [0.5], [0.0]]),
        "pourable": np.array([[0.0], [0.8], [0.0], [0.0], [0.49]]),
    }
    raw = [
        {
            "shape_id": "abc123",
            "semantic class": "TrashCan",
            "affordance": ["grasp", "contain", "pourable"],
            "full_shape": {"coordinate": coord, "label": scores},
        }
    ]
    path = tmp_path / "full_shape_test_data.pkl"
    path.write_bytes(pickle.dumps(raw, protocol=2))
    recs = read_records(path)
    want = [AFFORDANCES.index(n) for n in ("grasp", "pourable", "none", "grasp", "none")]
    np.testing.assert_array_equal(recs[0]["full_shape"]["label"], want)
    arrays = load_split(tmp_path, split="test", task="full")
    assert arrays.categories == ("trash_can",)
    np.testing.assert_array_equal(arrays.labels[0], want)
    pts = arrays.points[0]
    np.testing.assert_allclose(pts.mean(axis=0), 0, atol=1e-6)  # renormalised like OpenAD
    assert np.linalg.norm(pts, axis=1).max() == pytest.approx(1.0, abs=1e-6)


def test_canonical_category() -> None:
    assert canonical_category("StorageFurniture") == "storage_furniture"
    assert canonical_category("Mug") == "mug"
    assert canonical_category("trash_can") == "trash_can"


def test_class_weights_hand_example() -> None:
    labels = np.array([[0, 0, 0, 0, 0, 0, 0, 0], [1, 3, 3, 3, 3, 3, 3, 3]])
    # n = [8, 1, 0, 7]: w = (8/n)^(1/3) = [1, 2, 0 (absent), (8/7)^(1/3)]
    w = class_weights(labels, num_classes=4)
    np.testing.assert_allclose(w, [1.0, 2.0, 0.0, (8 / 7) ** (1 / 3)], rtol=1e-6)
    assert w.dtype == np.float32
    with pytest.raises(ValueError):
        class_weights(np.array([0, 4]), num_classes=4)


def test_assign_splits_is_stratified_and_deterministic() -> None:
    cats = [CATEGORIES[i % 5] for i in range(100)]
    a = assign_splits(cats, seed=0)
    assert a == assign_splits(cats, seed=0) and a != assign_splits(cats, seed=1)
    assert (a.count("train"), a.count("val"), a.count("test")) == (70, 10, 20)
    for cat in set(cats):
        mine = [s for s, c in zip(a, cats, strict=True) if c == cat]
        assert (mine.count("train"), mine.count("val"), mine.count("test")) == (14, 2, 4)
    tiny = assign_splits(["mug", "bowl", "knife"], seed=0)
    assert sorted(tiny) == ["test", "train", "val"]


def _dump(path: Path, obj: object) -> Path:
    path.write_bytes(pickle.dumps(obj))
    return path


def _rec(**over: object) -> dict:
    rec = {
        "shape_id": "x",
        "semantic class": "mug",
        "affordance": [],
        "full_shape": {"coordinate": np.zeros((4, 3)), "label": np.zeros(4, np.int64)},
    }
    rec.update(over)
    return rec


class _Evil:
    def __reduce__(self) -> tuple:
        return (os.system, ("echo owned > pwned.txt",))


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"this is not a pickle", "not a readable OpenAD pickle"),
        (pickle.dumps({"a": 1}), "expected a list of records"),
        (pickle.dumps([1]), "record 0 is a int"),
        (pickle.dumps([{"shape_id": "x"}]), "lacks 'semantic class'"),
        (pickle.dumps([_rec(full_shape=None)]), "has neither|expected a dict"),
        (
            pickle.dumps([_rec(full_shape={"coordinate": np.zeros((4, 2)), "label": np.zeros(4)})]),
            "shape \\(N, 3\\)",
        ),
        (
            pickle.dumps([_rec(full_shape={"coordinate": np.zeros((4, 3)), "label": np.zeros(5)})]),
            "'label' must have shape",
        ),
        (
            pickle.dumps(
                [_rec(full_shape={"coordinate": np.zeros((4, 3)), "label": np.full(4, 0.5)})]
            ),
            "non-integer",
        ),
        (
            pickle.dumps(
                [_rec(full_shape={"coordinate": np.zeros((4, 3)), "label": {"fly": np.zeros(4)}})]
            ),
            "unknown affordance",
        ),
        (pickle.dumps([_rec(partial={})]), "non-empty dict of views"),
        (pickle.dumps([_Evil()]), "refusing to load"),
    ],
)
def test_bad_files_raise_dataset_error(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "full_shape_train_data.pkl"
    path.write_bytes(content)
    with pytest.raises(DatasetError, match=message) as info:
        read_records(path)
    assert path.name in str(info.value)
    assert not (tmp_path / "pwned.txt").exists()


def test_load_split_errors(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="no such dataset file"):
        load_split(tmp_path, split="train")
    with pytest.raises(ConfigError, match="unknown split"):
        load_split(tmp_path, split="dev")
    with pytest.raises(ConfigError, match="unknown task"):
        load_split(tmp_path, split="train", task="segment")
    bad = _rec(full_shape={"coordinate": np.zeros((4, 3)), "label": np.full(4, 19)})
    _dump(tmp_path / "full_shape_train_data.pkl", [bad])
    with pytest.raises(DatasetError, match="out of range"):
        load_split(tmp_path, split="train")
    other = _rec(full_shape={"coordinate": np.zeros((5, 3)), "label": np.zeros(5, np.int64)})
    _dump(tmp_path / "full_shape_train_data.pkl", [_rec(), other])
    with pytest.raises(DatasetError, match="different point counts"):
        load_split(tmp_path, split="train")
    _dump(tmp_path / "partial_view_train_data.pkl", [_rec()])
    with pytest.raises(DatasetError, match="no 'partial' views"):
        load_split(tmp_path, split="train", task="partial")


def test_generate_rejects_bad_arguments(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="need shapes >= 1"):
        generate_dataset(tmp_path, shapes=0, seed=0, progress=False)
    with pytest.raises(ConfigError, match="unknown task"):
        generate_dataset(tmp_path, shapes=3, seed=0, task="nope", progress=False)
    with pytest.raises(ConfigError, match="unknown sides 'back'"):
        generate_dataset(tmp_path, shapes=3, seed=0, sides="back", progress=False)
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError):
        generate_dataset(tmp_path / "file", shapes=3, seed=0, progress=False)
