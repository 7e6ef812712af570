"""OpenAD's metrics, exactly, and the evaluation of a checkpoint on a dataset split.

Per point the predicted class is the argmax over the queried labels; true positives, false
positives and false negatives are accumulated over the whole split (not averaged per shape);
``IoU_c = TP_c / (TP_c + FP_c + FN_c)``; mIoU is the mean over all classes including ``none``;
``Acc`` = correct / all points; ``mAcc`` = mean over classes of ``TP_c / gt_c``. As in OpenAD's
code, a class absent from a split (no ground truth and no prediction) counts as 0 in the means
(its denominators get OpenAD's 1e-6).

Label sets for ``evaluate_checkpoint``: ``seen`` (the 19 class names), ``synonyms`` (OpenAD's
zero-shot test: labels.SYNONYMS in place of the names, same points), ``held-out`` (the 19
names, reported with the IoU of the held-out classes, which the training loss never saw), or a
text file with 19 labels in class order (one per line or comma-separated).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.errors import LabelError
from afford_logs.labels import AFFORDANCES, HELD_OUT, HELD_OUT_IDS, SYNONYMS

if TYPE_CHECKING:
    import torch

    from afford_logs.model.structure import TrainingSplit

EPS = 1e-6  # OpenAD's denominator guard
METRIC_KEYS: tuple[str, ...] = ("mIoU", "Acc", "mAcc")
"""The one spelling of the aggregate metrics in every report, log and JSON output (OpenAD's)."""


def confusion_matrix(
    pred: NDArray[np.int64], gt: NDArray[np.int64], *, num_classes: int
) -> NDArray[np.int64]:
    """Return the (C, C) confusion matrix, rows = ground truth, columns = prediction.

    Points whose ground truth is outside 0..C-1 (e.g. an ignore index) are skipped.
    """
    pred = np.asarray(pred).reshape(-1)
    gt = np.asarray(gt).reshape(-1)
    keep = (gt >= 0) & (gt < num_classes)
    flat = gt[keep].astype(np.int64) * num_classes + pred[keep].astype(np.int64)
    return np.bincount(flat, minlength=num_classes * num_classes).reshape(num_classes, num_classes)


def metrics_from_confusion(conf: NDArray[np.int64]) -> dict[str, Any]:
    """Return {"mIoU", "Acc", "mAcc", "iou" (per class), "acc" (per class), "points"}; 0..1."""
    conf = np.asarray(conf, dtype=np.float64)
    tp = np.diag(conf)
    gt = conf.sum(axis=1)
    pred = conf.sum(axis=0)
    union = gt + pred - tp  # TP + FN + FP
    iou = tp / (union + EPS)
    acc_c = tp / (gt + EPS)
    total = conf.sum()
    return {
        "mIoU": float(iou.mean()),
        "Acc": float(tp.sum() / total) if total else 0.0,
        "mAcc": float(acc_c.mean()),
        "iou": [float(v) for v in iou],
        "acc": [float(v) for v in acc_c],
        "points": int(total),
    }


def resolve_label_set(spec: str) -> tuple[str, list[str]]:
    """Return (set name, 19 query labels in class order) for seen|synonyms|held-out|FILE."""
    if spec == "seen":
        return "seen", list(AFFORDANCES)
    if spec == "synonyms":
        return "synonyms", list(SYNONYMS)
    if spec in ("held-out", "held_out", "heldout"):
        return "held-out", list(AFFORDANCES)
    path = Path(spec)
    if not path.is_file():
        raise LabelError(
            f"--labels {spec!r}: use seen, synonyms, held-out, or a text file with "
            f"{len(AFFORDANCES)} labels in class order"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise LabelError(f"cannot read label file {path}: {err}") from err
    labels = [" ".join(s.split()) for s in re.split(r"[,\n]", text) if s.strip()]
    if len(labels) != len(AFFORDANCES):
        raise LabelError(
            f"label file {path} has {len(labels)} labels; it needs {len(AFFORDANCES)}, one per "
            f"class in the order {', '.join(AFFORDANCES)}"
        )
    return path.name, labels


def evaluate_arrays(
    predict: Callable[[NDArray[np.float32]], NDArray[np.float32]],
    points: NDArray[np.float32],
    labels: NDArray[np.int64],
    *,
    num_classes: int,
    batch: int = 16,
    progress: bool = False,
    desc: str = "eval",
) -> NDArray[np.int64]:
    """Run ``predict`` ((b, N, 3) -> (b, N, C) scores) over a split; return the confusion matrix."""
    from tqdm import tqdm

    conf = np.zeros((num_classes, num_classes), dtype=np.int64)
    starts = range(0, len(points), batch)
    for s in tqdm(starts, desc=desc, unit="batch", disable=not progress, leave=False):
        scores = predict(points[s : s + batch])
        conf += confusion_matrix(scores.argmax(-1), labels[s : s + batch], num_classes=num_classes)
    return conf


def evaluate_checkpoint(
    *,
    checkpoint: str | Path | None,
    data: str | Path,
    split: str = "test",
    labels: str = "seen",
    task: str = "full",
    device: str = "cpu",
    clip_checkpoint: str | Path | None = None,
    batch: int = 16,
    progress: bool = True,
) -> dict[str, Any]:
    """Evaluate a checkpoint on a split; returns a JSON-able report (metrics in 0..1).

    Affordance checkpoints: OpenAD metrics over the 19 classes with the chosen label set.
    Teacher checkpoints: part-segmentation metrics over the split's part classes.
    """
    from afford_logs.data.datasets import load_split
    from afford_logs.model.network import build_from_checkpoint, read_checkpoint
    from afford_logs.model.predictor import default_checkpoint_path, load_predictor

    path = Path(checkpoint) if checkpoint is not None else default_checkpoint_path()
    obj = read_checkpoint(path)
    predict: Callable[[NDArray[np.float32]], NDArray[np.float32]]
    if obj["kind"] == "teacher":
        task = set_name = "parts"
        arrays = load_split(data, split=split, task=task)
        classes = query = list(arrays.class_names)
        predict = _part_scores(build_from_checkpoint(obj, source=str(path)), device=device)
    else:
        set_name, query = resolve_label_set(labels)
        arrays = load_split(data, split=split, task=task)
        classes = list(AFFORDANCES)
        predictor = load_predictor(path, device=device, clip_checkpoint=clip_checkpoint)
        predict = lambda p: predictor.predict(p, query)  # noqa: E731
    conf = evaluate_arrays(
        predict,
        arrays.points,
        arrays.labels,
        num_classes=len(classes),
        batch=batch,
        progress=progress,
    )
    report: dict[str, Any] = {
        "checkpoint": path.name,
        "split": split,
        "task": task,
        "label_set": set_name,
        "labels": query,
        "classes": classes,
        "shapes": len(arrays.points),
        **metrics_from_confusion(conf),
    }
    if obj["kind"] == "teacher":
        return report
    report["confusion"] = conf.tolist()
    held = [report["iou"][i] for i in HELD_OUT_IDS]
    report["held_out"] = {
        "classes": list(HELD_OUT),
        "iou": held,
        "mIoU": float(np.mean(held)),
        "acc": [report["acc"][i] for i in HELD_OUT_IDS],
    }
    return report


def _part_scores(net: Any, *, device: str) -> Callable[[NDArray[np.float32]], NDArray[np.float32]]:
    """Return (b, N, 3) -> (b, N, parts) log-probabilities of a teacher network."""
    import torch

    from afford_logs.model.network import torch_device

    net = net.to(torch_device(device)).eval()

    def predict(points: NDArray[np.float32]) -> NDArray[np.float32]:
        with torch.inference_mode():
            log_probs, _ = net(torch.from_numpy(np.ascontiguousarray(points)).to(device))
        return log_probs.float().cpu().numpy()

    return predict


def format_report(report: dict[str, Any]) -> str:
    """Return the report as a plain-text table (percentages, like OpenAD's logs)."""
    lines = [
        f"{report['checkpoint']}  split={report['split']}  task={report['task']}  "
        f"labels={report['label_set']}  shapes={report['shapes']}  points={report['points']}",
        f"mIoU {100 * report['mIoU']:6.2f}   Acc {100 * report['Acc']:6.2f}   "
        f"mAcc {100 * report['mAcc']:6.2f}",
        "",
        f"{'class':<14}{'query':<16}{'IoU':>8}{'Acc':>8}",
    ]
    held = set(report.get("held_out", {}).get("classes", []))
    for name, query, iou, acc in zip(
        report["classes"], report["labels"], report["iou"], report["acc"], strict=True
    ):
        mark = " *" if name in held else ""
        lines.append(f"{name:<14}{query:<16}{100 * iou:8.2f}{100 * acc:8.2f}{mark}")
    if "held_out" in report:
        h = report["held_out"]
        lines.append("")
        lines.append(
            f"held-out classes (*, never in the training loss): mIoU {100 * h['mIoU']:.2f}"
        )
    return "\n".join(lines)


def evaluate_net(
    net: torch.nn.Module,
    data: TrainingSplit,
    *,
    text: torch.Tensor | None,
    num_classes: int,
    device: torch.device,
    batch: int = 32,
) -> dict[str, Any]:
    """Metrics of ``net`` on a prepared split (targets as trained: seen indices or part ids).

    The split's cached structure, when it has one, spares the network its neighbour search.
    """
    import torch

    from afford_logs.model.structure import batch_tensors

    was_training = net.training
    net.eval()
    conf = np.zeros((num_classes, num_classes), dtype=np.int64)
    with torch.inference_mode():
        for s in range(0, len(data), batch):
            rows = np.arange(s, min(s + batch, len(data)))
            xyz = torch.from_numpy(data.points[rows]).to(device)
            st = batch_tensors(data.structure, rows, device) if data.structure else None
            args = (xyz,) if text is None else (xyz, text)
            out = net(*args, fps_sorted=True, structure=st)
            pred = out[0].argmax(-1).cpu().numpy()
            conf += confusion_matrix(pred, data.targets[rows], num_classes=num_classes)
    net.train(was_training)
    return metrics_from_confusion(conf)
