"""``eval-recording``: score an ``infer`` output of a synthetic recording against its ground truth.

The output MCAP carries the recording's ground-truth images (object id and affordance class
per depth pixel, see docs/recordings.md) next to ``/afford/points``, whose ``pixel_index``
field says which depth pixel each predicted point came from. So both sides are sets of pixels:

* Objects: a predicted object matches a ground-truth object when the IoU of their pixel sets
  is at least ``iou_threshold`` (0.5); each is matched at most once, best IoU first. The
  ground-truth set of object k is its pixels with valid depth; objects with fewer than
  ``min_gt_points`` such pixels (a sliver at the image border) are left out. Precision =
  matched / predicted, recall = matched / ground-truth objects, over all frames.
* Points: over the matched pairs, the pixels in both sets; the predicted class is the query
  label of the point mapped to the 19 OpenAD classes (the class name, spaces or underscores
  alike, or OpenAD's synonym of it); a label that is neither never counts as correct. Scores
  are over the 19 classes: an infer run without ``--labels`` queried all of them; one that
  queried a few can only get the others wrong. mIoU is
  OpenAD's IoU_c = TP_c / (TP_c + FP_c + FN_c) averaged over the classes that occur in the
  ground truth or the predictions (a recording holds a few classes, not all 19); Acc =
  correct / all; mAcc = mean over ground-truth classes of TP_c / GT_c.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.errors import ConfigError, RecordingError
from afford_logs.labels import AFFORDANCES, NUM_CLASSES, SYNONYMS
from afford_logs.types import FramePrediction


def label_to_class(label: str) -> int:
    """Return the OpenAD class id of a query label (name or synonym), -1 when it is neither."""
    key = " ".join(label.strip().lower().replace("_", " ").split())
    names = [a.replace("_", " ") for a in AFFORDANCES]
    if key in names:
        return names.index(key)
    syn = [s.lower() for s in SYNONYMS]
    if key in syn:
        return syn.index(key)
    return -1


def read_predictions(path: Path) -> dict[int, FramePrediction]:
    """Return stamp_ns -> FramePrediction of every /afford/frame in ``path`` (with its points).

    Holds the whole run in memory (for a few frames, as a picture needs); eval-recording
    streams them instead (:class:`_Aligned`).
    """
    out = {stamp: pred for _, stamp, pred in _predictions(path)}
    if not out:
        raise RecordingError(
            f"{path} has no /afford/frame messages: pass an output of `afford-logs infer`"
        )
    return out


def _predictions(path: Path) -> Iterator[tuple[int, int, FramePrediction]]:
    """Yield ``(log_time_ns, stamp_ns, prediction)`` of every /afford/frame with its points.

    One pass in log-time order; infer writes a frame's /afford/points and /afford/frame at the
    same log time, so a message waits for its partner only briefly and memory stays flat.
    """
    from afford_logs.io.afford_msgs import (
        FRAME_MSGTYPE,
        FRAME_TOPIC,
        POINTS_MSGTYPE,
        POINTS_TOPIC,
        decode_prediction,
    )
    from afford_logs.io.mcap_in import read_messages
    from afford_logs.io.ros_msgs import header_stamp_ns

    waiting: dict[str, dict[int, Any]] = {FRAME_TOPIC: {}, POINTS_TOPIC: {}}
    for m in read_messages(
        path, decode={FRAME_MSGTYPE, POINTS_MSGTYPE}, topics=[FRAME_TOPIC, POINTS_TOPIC]
    ):
        stamp = header_stamp_ns(m.msg.header)
        other = POINTS_TOPIC if m.topic == FRAME_TOPIC else FRAME_TOPIC
        partner = waiting[other].pop(stamp, None)
        if partner is None:
            for topic, pending in waiting.items():  # partners share a log time: drop the past
                for old in [s for s, p in pending.items() if p.log_time_ns < m.log_time_ns]:
                    if topic == FRAME_TOPIC:
                        raise RecordingError(
                            f"{path}: {FRAME_TOPIC} at stamp {old} has no {POINTS_TOPIC}"
                        )
                    del pending[old]
            waiting[m.topic][stamp] = m
            continue
        frame, cloud = (m, partner) if m.topic == FRAME_TOPIC else (partner, m)
        pred = decode_prediction(cloud.msg, frame.msg, log_time_ns=frame.log_time_ns)
        if pred.pixel_index is None:
            raise RecordingError(f"{path}: {POINTS_TOPIC} has no pixel_index field")
        yield frame.log_time_ns, stamp, pred
    if waiting[FRAME_TOPIC]:
        stamp = next(iter(waiting[FRAME_TOPIC]))
        raise RecordingError(f"{path}: {FRAME_TOPIC} at stamp {stamp} has no {POINTS_TOPIC}")


class _Aligned:
    """The predictions of an infer output looked up by depth frame, read only as far as needed.

    Predictions come in log-time order like the depth frames; those whose depth frame has gone
    by unmatched are dropped, so only a frame's worth is held.
    """

    def __init__(self, path: Path) -> None:
        self._stream = _predictions(path)
        self._ahead: dict[int, tuple[int, FramePrediction]] = {}  # stamp -> (log time, pred)
        self._last_log_ns: int | None = None
        self._done = False
        self.seen = 0  # predictions read so far

    def get(self, frame_log_ns: int, stamp_ns: int) -> FramePrediction | None:
        """The prediction of the depth frame with this log time and stamp, if infer made one."""
        while not self._done and (self._last_log_ns is None or self._last_log_ns <= frame_log_ns):
            item = next(self._stream, None)
            if item is None:
                self._done = True
                break
            log_ns, stamp, pred = item
            self._ahead[stamp] = (log_ns, pred)
            self._last_log_ns = log_ns
            self.seen += 1
        found = self._ahead.pop(stamp_ns, None)
        for stamp in [s for s, (t, _) in self._ahead.items() if t < frame_log_ns]:
            del self._ahead[stamp]  # its depth frame has gone by unmatched
        return found[1] if found is not None else None

    def drain(self) -> None:
        """Read the rest (a damaged tail is an error even when no depth frame needs it)."""
        while not self._done and next(self._stream, None) is not None:
            self.seen += 1
        self._done = True


def evaluate_recording(
    *, src: str | Path, iou_threshold: float = 0.5, min_gt_points: int = 100
) -> dict[str, Any]:
    """Score an infer output of a synthetic recording; see the module docstring.

    Returns {"precision", "recall", "mIoU", "Acc", "mAcc", "frames", "tp", "fp", "fn",
    "per_class_iou", "labels", "classes_queried", "label_classes", "confusion"};
    ``classes_queried`` is how many of the 19 classes the output's labels name (19 for infer's
    default query; with fewer, points of the others can only be wrong); ``confusion`` the
    (19, 20) point counts, ground truth x prediction (the last column: a label of no class),
    which :func:`pool_reports` sums over recordings. Raises RecordingError when ``src`` is not an
    infer output or carries no ground truth.
    """
    from afford_logs.io.bags import open_recording

    if not 0 < iou_threshold <= 1:  # nan fails too
        raise ConfigError(f"--iou must be in (0, 1], got {iou_threshold}")
    path = Path(src)
    preds = _Aligned(path)
    tp = fp = fn = 0
    confusion = np.zeros((NUM_CLASSES, NUM_CLASSES + 1), np.int64)  # gt x (pred, unknown)
    frames = 0
    labels: tuple[str, ...] = ()
    classes = np.zeros(0, np.int64)
    with open_recording(path) as rec:
        for frame in rec.depth_frames():
            pred = preds.get(frame.log_time_ns, frame.stamp_ns)
            if pred is None:
                continue  # not processed (--stride, --max-frames)
            gt = frame.ground_truth
            if gt is None:
                raise RecordingError(
                    f"{path} carries no ground-truth images for {frame.topic}: eval-recording "
                    "needs the infer output of a synthetic recording (afford-logs synth recording)"
                )
            if pred.labels != labels:
                labels = pred.labels
                classes = np.array([label_to_class(lab) for lab in labels], np.int64)
            frames += 1
            depth = frame.depth_m.reshape(-1)
            valid = np.isfinite(depth) & (depth > 0)
            gt_obj = np.where(valid, gt.object_ids.reshape(-1).astype(np.int64), 0)
            gt_aff = gt.affordance_ids.reshape(-1).astype(np.int64)
            gt_sizes = np.bincount(gt_obj)
            gt_ids = [k for k in range(1, len(gt_sizes)) if gt_sizes[k] >= min_gt_points]
            assert pred.pixel_index is not None  # checked by read_predictions
            pix_all = pred.pixel_index
            pairs = _match(pred.object_ids, pix_all, gt_obj, gt_sizes, gt_ids, iou_threshold)
            pred_ids = np.unique(pred.object_ids)
            tp += len(pairs)
            fp += len(pred_ids) - len(pairs)
            fn += len(gt_ids) - len(pairs)
            for pred_id, gt_id in pairs:
                mine = pred.object_ids == pred_id
                pix = pix_all[mine]
                both = gt_obj[pix] == gt_id
                pred_cls = classes[pred.affordance_ids[mine][both]]
                pred_cls = np.where(pred_cls < 0, NUM_CLASSES, pred_cls)
                flat = gt_aff[pix[both]] * (NUM_CLASSES + 1) + pred_cls
                confusion += np.bincount(flat, minlength=confusion.size).reshape(confusion.shape)
    preds.drain()
    if preds.seen == 0:
        raise RecordingError(
            f"{path} has no /afford/frame messages: pass an output of `afford-logs infer`"
        )
    if frames == 0:
        raise RecordingError(f"{path}: no /afford/frame matches a depth frame of the recording")
    return _metrics(confusion, tp=tp, fp=fp, fn=fn, frames=frames, labels=labels, classes=classes)


def _match(
    object_id: NDArray[np.int64],
    pixel_index: NDArray[np.int64],
    gt_obj: NDArray[np.int64],
    gt_sizes: NDArray[np.int64],
    gt_ids: list[int],
    threshold: float,
) -> list[tuple[int, int]]:
    """Greedy one-to-one matching of predicted to ground-truth objects by pixel IoU."""
    candidates = []
    for pred_id in np.unique(object_id):
        pix = pixel_index[object_id == pred_id]
        inter = np.bincount(gt_obj[pix], minlength=len(gt_sizes))
        for k in gt_ids:
            iou = inter[k] / (len(pix) + gt_sizes[k] - inter[k])
            if iou >= threshold:
                candidates.append((float(iou), int(pred_id), k))
    pairs, used_p, used_g = [], set(), set()
    for _, p, g in sorted(candidates, reverse=True):
        if p not in used_p and g not in used_g:
            pairs.append((p, g))
            used_p.add(p)
            used_g.add(g)
    return pairs


def _metrics(
    confusion: NDArray[np.int64],
    *,
    tp: int,
    fp: int,
    fn: int,
    frames: int,
    labels: tuple[str, ...],
    classes: NDArray[np.int64],
) -> dict[str, Any]:
    hits = np.diag(confusion[:, :NUM_CLASSES]).astype(np.float64)
    gt_count = confusion.sum(axis=1).astype(np.float64)
    pred_count = confusion[:, :NUM_CLASSES].sum(axis=0).astype(np.float64)
    union = gt_count + pred_count - hits
    present = union > 0
    iou = np.divide(hits, union, out=np.zeros_like(hits), where=present)
    total = float(gt_count.sum())
    in_gt = gt_count > 0
    return {
        "precision": tp / (tp + fp) if tp + fp else 0.0,
        "recall": tp / (tp + fn) if tp + fn else 0.0,
        "mIoU": float(iou[present].mean()) if present.any() else 0.0,
        "Acc": float(hits.sum() / total) if total else 0.0,
        "mAcc": float((hits[in_gt] / gt_count[in_gt]).mean()) if in_gt.any() else 0.0,
        "frames": frames,
        "tp": tp,
        "fp": fp,
        "fn": fn,
        "points": int(total),
        "per_class_iou": {AFFORDANCES[c]: float(iou[c]) for c in np.flatnonzero(present)},
        "labels": list(labels),
        "classes_queried": len({int(c) for c in classes.tolist() if c >= 0}),
        "label_classes": {
            lab: (AFFORDANCES[c] if c >= 0 else None)
            for lab, c in zip(labels, classes.tolist(), strict=True)
        },
        "confusion": confusion.tolist(),
    }


def pool_reports(reports: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Score several recordings as one set: confusions and object counts summed, then metrics.

    :func:`evaluate_recording`'s mIoU is over the classes present in one recording's ground
    truth or predictions, so even one stray point of a class the recording lacks adds a class
    of IoU 0 and moves it by several points; pooled, a class counts once over the whole set
    (OpenAD's mIoU over a test split). Returns the keys of :func:`evaluate_recording`
    (``labels`` and ``label_classes`` those of the first report).
    """
    if not reports:
        raise ValueError("no reports to pool")
    confusion = np.sum([np.asarray(r["confusion"], np.int64) for r in reports], axis=0)
    first = reports[0]
    classes = np.array([label_to_class(lab) for lab in first["labels"]], np.int64)
    return _metrics(
        confusion,
        tp=sum(r["tp"] for r in reports),
        fp=sum(r["fp"] for r in reports),
        fn=sum(r["fn"] for r in reports),
        frames=sum(r["frames"] for r in reports),
        labels=tuple(first["labels"]),
        classes=classes,
    )
