"""OpenAD metrics against a hand-computed confusion matrix; label sets; checkpoint evaluation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from afford_logs.data.datasets import generate_dataset
from afford_logs.errors import LabelError
from afford_logs.evaluate import (
    METRIC_KEYS,
    confusion_matrix,
    evaluate_checkpoint,
    format_report,
    metrics_from_confusion,
    resolve_label_set,
)
from afford_logs.labels import AFFORDANCES, HELD_OUT, SYNONYMS
from afford_logs.train import TrainConfig, train


def test_metrics_match_hand_computed_confusion() -> None:
    gt = np.array([0, 0, 1, 1, 2, 2])
    pred = np.array([0, 1, 1, 1, 0, 2])
    conf = confusion_matrix(pred, gt, num_classes=4)
    assert conf.tolist() == [[1, 1, 0, 0], [0, 2, 0, 0], [1, 0, 1, 0], [0, 0, 0, 0]]
    m = metrics_from_confusion(conf)
    # IoU: class 0 = 1/(1+1+1), class 1 = 2/(2+1+0), class 2 = 1/(1+0+1), class 3 absent = 0
    np.testing.assert_allclose(m["iou"], [1 / 3, 2 / 3, 1 / 2, 0.0], atol=1e-6)
    assert m["mIoU"] == pytest.approx((1 / 3 + 2 / 3 + 1 / 2) / 4, abs=1e-6)
    assert m["Acc"] == pytest.approx(4 / 6)
    assert m["mAcc"] == pytest.approx((1 / 2 + 1 + 1 / 2 + 0) / 4, abs=1e-6)
    assert m["points"] == 6


def test_metric_keys_have_one_spelling() -> None:
    """eval, eval-recording and the training log name the aggregates alike (METRIC_KEYS)."""
    from afford_logs.cli.eval_recording import JSON_KEYS
    from afford_logs.evaluate_recording import _metrics

    assert METRIC_KEYS == ("mIoU", "Acc", "mAcc")
    assert set(METRIC_KEYS) <= set(metrics_from_confusion(np.eye(3, dtype=np.int64)))
    conf = np.zeros((len(AFFORDANCES), len(AFFORDANCES) + 1), np.int64)
    rec = _metrics(conf, tp=0, fp=0, fn=0, frames=1, labels=(), classes=np.zeros(0, np.int64))
    assert set(METRIC_KEYS) <= set(rec) and set(METRIC_KEYS) <= set(JSON_KEYS)


def test_results_table_reads_the_kept_logs() -> None:
    """docs/results/early/make_table.py prints, from the logs kept there, the table docs/results.md
    shows (the logs' keys are data written before the metric keys were unified)."""
    import contextlib
    import io
    import runpy

    root = Path(__file__).resolve().parents[1]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        runpy.run_path(
            str(root / "docs" / "results" / "early" / "make_table.py"), run_name="__main__"
        )
    lines = [line for line in buf.getvalue().splitlines() if line.strip()]
    assert len(lines) >= 10
    doc = (root / "docs" / "results.md").read_text(encoding="utf-8")
    assert [line for line in lines if line not in doc] == []


def test_absent_label_split_of_the_results_script() -> None:
    """docs/results/absent_labels.py sorts wrong points into a label the shape lacks, another
    label it has, or a missed affordance (``none``), skipping ignored points."""
    import runpy

    root = Path(__file__).resolve().parents[1]
    split = runpy.run_path(str(root / "docs" / "results" / "absent_labels.py"))["_split_errors"]
    # shape 0 has labels {0, 1}; shape 1 has {2, 3(none)}; -100 is ignored
    gt = np.array([[0, 0, 1, 1, -100], [2, 2, 3, 3, 3]])
    pred = np.array([[0, 2, 0, 3, 2], [2, 0, 3, 2, 3]])
    out = split(pred, gt, none_id=3, num_classes=4)
    # correct: (0,0) (1,0) (1,2) (1,4); absent: (0,1)->2 (1,1)->0; present: (0,2)->0 (1,3)->2;
    # missed: (0,3)->none
    assert out == {"points": 9.0, "correct": 4.0, "absent": 2.0, "present": 2.0, "missed": 1.0}
    gt2, pred2 = np.array([[0, 3, 3]]), np.array([[3, 3, 0]])  # a missed point: 0 -> none
    out2 = split(pred2, gt2, none_id=3, num_classes=4)
    assert out2 == {"points": 3.0, "correct": 1.0, "absent": 0.0, "present": 1.0, "missed": 1.0}


def test_confusion_accumulates_and_skips_ignored() -> None:
    gt = np.array([[0, 1, -100], [1, 1, 0]])
    pred = np.array([[0, 0, 1], [1, 1, 0]])
    conf = confusion_matrix(pred, gt, num_classes=2)
    assert conf.tolist() == [[2, 0], [1, 2]]


def test_label_sets(tmp_path: Path) -> None:
    assert resolve_label_set("seen") == ("seen", list(AFFORDANCES))
    assert resolve_label_set("synonyms") == ("synonyms", list(SYNONYMS))
    f = tmp_path / "mine.txt"
    f.write_text("\n".join(f"word {i}" for i in range(19)))
    assert resolve_label_set(str(f))[1][3] == "word 3"
    f.write_text("a, b, c")
    with pytest.raises(LabelError, match="needs 19"):
        resolve_label_set(str(f))
    with pytest.raises(LabelError):
        resolve_label_set("nonsense")


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    data = tmp_path_factory.mktemp("evdata")
    generate_dataset(data, shapes=30, seed=1, points=512, views=1, progress=False)
    ck = data / "s.pt"
    train(TrainConfig(epochs=1, max_steps=1), data=data, out=ck, progress=False)
    return data, ck


def test_evaluate_checkpoint_label_sets(trained: tuple[Path, Path]) -> None:
    data, ck = trained
    seen = evaluate_checkpoint(checkpoint=ck, data=data, split="test", progress=False)
    syn = evaluate_checkpoint(
        checkpoint=ck, data=data, split="test", labels="synonyms", progress=False
    )
    held = evaluate_checkpoint(
        checkpoint=ck, data=data, split="test", labels="held-out", progress=False
    )
    assert seen["points"] == syn["points"] == held["points"] > 0
    assert syn["labels"] == list(SYNONYMS) and seen["labels"] == list(AFFORDANCES)
    assert np.array(seen["confusion"]).sum() == seen["points"]
    assert held["held_out"]["classes"] == list(HELD_OUT) and len(held["held_out"]["iou"]) == 3
    for r in (seen, syn, held):
        assert 0.0 <= r["mIoU"] <= 1.0 and len(r["iou"]) == 19
    assert "held-out classes" in format_report(held)
    partial = evaluate_checkpoint(
        checkpoint=ck, data=data, split="val", task="partial", progress=False
    )
    assert partial["task"] == "partial" and partial["points"] > 0


def test_pooled_recordings_count_a_stray_class_once() -> None:
    """pool_reports sums the confusions: a class one recording predicts on a stray point and
    another holds counts once over the set instead of as an IoU of 0 in the first."""
    from afford_logs.evaluate_recording import _metrics, pool_reports

    shape = (len(AFFORDANCES), len(AFFORDANCES) + 1)
    labels = tuple(AFFORDANCES)
    classes = np.arange(len(AFFORDANCES), dtype=np.int64)
    a, b = np.zeros(shape, np.int64), np.zeros(shape, np.int64)
    a[0, 0], a[0, 5] = 99, 1  # 100 points of class 0, one of them called class 5
    b[5, 5] = 10  # 10 points of class 5, all right
    ra = _metrics(a, tp=1, fp=0, fn=0, frames=2, labels=labels, classes=classes)
    rb = _metrics(b, tp=1, fp=1, fn=1, frames=3, labels=labels, classes=classes)
    assert ra["mIoU"] == pytest.approx((0.99 + 0.0) / 2) and rb["mIoU"] == pytest.approx(1.0)
    pooled = pool_reports([ra, rb])
    assert pooled["mIoU"] == pytest.approx((99 / 100 + 10 / 11) / 2)
    assert pooled["per_class_iou"] == pytest.approx({AFFORDANCES[0]: 0.99, AFFORDANCES[5]: 10 / 11})
    assert pooled["Acc"] == pytest.approx(109 / 110)
    assert (pooled["tp"], pooled["fp"], pooled["fn"], pooled["frames"]) == (2, 1, 1, 5)
    assert pooled["precision"] == pytest.approx(2 / 3)
    assert pool_reports([ra])["mIoU"] == pytest.approx(ra["mIoU"])
    with pytest.raises(ValueError, match="no reports"):
        pool_reports([])
