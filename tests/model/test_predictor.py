"""Checkpoints and the Predictor: round trip, input order, labels cached or encoded, bad files."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
import torch

from afford_logs.errors import CheckpointError
from afford_logs.labels import AFFORDANCES, SEEN, SYNONYMS
from afford_logs.model.backbones import TeacherConfig, TeacherNet
from afford_logs.model.network import AffordanceNet, ModelConfig, load_teacher, save_checkpoint
from afford_logs.model.predictor import default_checkpoint_path, load_predictor
from afford_logs.model.sampling import fps_order_batch
from afford_logs.model.text import get_text_encoder


def _clouds(b: int, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(b, n, 3)).astype(np.float32)
    return pts / np.linalg.norm(pts, axis=-1).max(axis=1)[:, None, None]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, AffordanceNet]:
    torch.manual_seed(0)
    cfg = ModelConfig.default(backbone="student", head="tpc", dim=384)
    net = AffordanceNet(cfg).train()
    text = get_text_encoder("minilm").encode(list(SEEN))
    with torch.no_grad():  # non-trivial BatchNorm statistics
        for s in range(3):
            net(torch.from_numpy(_clouds(4, 1024, seed=s)), text)
    net.eval()
    labels = list(dict.fromkeys(AFFORDANCES + SYNONYMS))
    path = tmp_path_factory.mktemp("ck") / "student.pt"
    save_checkpoint(
        path,
        model=net,
        kind="affordance",
        config=asdict(cfg),
        labels=SEEN,
        text_encoder="minilm",
        label_embeddings=(labels, get_text_encoder("minilm").encode(labels)),
    )
    return path, net


def test_round_trip_gives_identical_outputs(checkpoint: tuple[Path, AffordanceNet]) -> None:
    path, net = checkpoint
    pred = load_predictor(path)
    assert pred.labels_trained == SEEN and pred.text_encoder == "minilm" and pred.num_points == 2048
    pts = _clouds(3, 2048, seed=7)
    labels = ["grasp", "pour", "none"]
    got = pred.predict(pts, labels)
    order = fps_order_batch(pts)
    sorted_pts = torch.from_numpy(np.take_along_axis(pts, order[..., None], axis=1))
    with torch.inference_mode():
        want_sorted = net(sorted_pts, pred.embed(labels), fps_sorted=True)[0].exp().numpy()
    want = np.empty_like(want_sorted)
    np.put_along_axis(want, order[..., None], want_sorted, axis=1)
    assert got.shape == (3, 2048, 3) and got.dtype == np.float32
    np.testing.assert_array_equal(got, want)
    np.testing.assert_allclose(got.sum(-1), 1.0, atol=1e-5)
    # same answers whatever the order of the rows (they are returned in input order)
    perm = np.random.default_rng(0).permutation(2048)
    np.testing.assert_allclose(pred.predict(pts[:1, perm], labels)[0], got[0, perm], atol=1e-5)


def test_new_labels_are_encoded_cached_ones_reused(checkpoint: tuple[Path, AffordanceNet]) -> None:
    pred = load_predictor(checkpoint[0])
    cached = pred.embed(["grasp"])
    assert torch.allclose(cached[0], get_text_encoder("minilm").encode(["grasp"])[0], atol=1e-5)
    probs = pred.predict(_clouds(1, 600), ["hold the handle", "none"])
    assert probs.shape == (1, 600, 2)


def test_bad_checkpoints_raise_checkpoint_error(tmp_path: Path) -> None:
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="not a torch checkpoint"):
        load_predictor(junk)
    other = tmp_path / "other.pt"
    torch.save({"model": {}}, other)
    with pytest.raises(CheckpointError, match="not an afford-logs checkpoint"):
        load_predictor(other)
    with pytest.raises(CheckpointError, match="not found"):
        load_predictor(tmp_path / "missing.pt")
    teacher = TeacherNet(TeacherConfig(num_classes=3))
    tpath = tmp_path / "teacher.pt"
    save_checkpoint(
        tpath,
        model=teacher,
        kind="teacher",
        config=asdict(teacher.cfg),
        labels=["a", "b", "c"],
        text_encoder=None,
    )
    with pytest.raises(CheckpointError, match="teacher checkpoint"):
        load_predictor(tpath)
    assert not any(p.requires_grad for p in load_teacher(tpath).parameters())


def test_default_checkpoint_missing_is_a_clear_error() -> None:
    if default_checkpoint_path().is_file():
        assert load_predictor(None).labels_trained
    else:
        with pytest.raises(CheckpointError, match="--model"):
            load_predictor(None)


def test_a_failed_checkpoint_write_leaves_the_old_file_and_no_leftovers(tmp_path: Path) -> None:
    teacher = TeacherNet(TeacherConfig(num_classes=3))
    path = tmp_path / "teacher.pt"
    args = {
        "model": teacher,
        "kind": "teacher",
        "config": asdict(teacher.cfg),
        "text_encoder": None,
    }
    save_checkpoint(path, labels=["a", "b", "c"], **args)
    before = path.read_bytes()
    with pytest.raises(AttributeError):  # a lambda cannot be pickled: torch.save fails midway
        save_checkpoint(path, labels=["x", "y", "z"], meta={"bad": lambda: 0}, **args)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["teacher.pt"]


def test_predict_points_answers_every_point_of_a_large_object(
    checkpoint: tuple[Path, AffordanceNet],
) -> None:
    from afford_logs.geometry.crops import crop_object, map_to_points

    pred = load_predictor(checkpoint[0])
    rng = np.random.default_rng(11)
    # an object of 20,000 points in camera coordinates (not normalised: metres, 1.3 m away)
    points = (rng.normal(size=(20_000, 3)) * [0.08, 0.12, 0.05] + [0.1, 0.0, 1.3]).astype(
        np.float32
    )
    labels = ["grasp", "contain", "none"]
    got = pred.predict_points(points, labels)
    assert got.labels == tuple(labels) and got.crop.points.shape == (20_000, 3)
    assert got.scores.shape == (20_000, 3) and got.scores.dtype == np.float32
    np.testing.assert_allclose(got.scores.sum(axis=1), 1.0, atol=1e-5)
    assert (got.label_ids == got.scores.argmax(axis=1)).all()
    # the same as the steps done by hand: crop, predict the normalised sample, map back
    crop = crop_object(points)
    assert (got.crop.sample == crop.sample).all()
    probs = pred.predict(crop.normalised[None], labels, fps_sorted=True)[0]  # (2048, L)
    np.testing.assert_allclose(got.scores, map_to_points(crop, probs), atol=1e-6)
    # and the prediction does not depend on where the object is or how large
    moved = pred.predict_points(points * 2.0 + np.float32(5.0), labels)
    np.testing.assert_allclose(moved.scores, got.scores, atol=1e-4)
    timings: dict[str, float] = {}
    assert pred.predict_crops([], labels, timings=timings) == []
    assert set(timings) == {"model", "sample"}
