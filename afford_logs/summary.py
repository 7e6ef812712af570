"""Per-object summaries of per-point predictions (numpy only): what ``/afford/frame`` says.

An object's summary is the share of its points whose arg-max is each label, the best score of
each label, and the dominant label: the most frequent one other than ``none``, and ``none``
only when no point prefers another label. ``infer`` summarises each object it predicts, the
Rerun boxes of ``view`` and ``infer --rrd`` are labelled with the same dominant label.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from afford_logs.geometry.localize import column_max, column_min
from afford_logs.types import ObjectPrediction, UpSource


def dominant_ids(counts: NDArray[np.integer], labels: Sequence[str]) -> NDArray[np.int64]:
    """Return the dominant label (K,) of each row of per-label point ``counts`` (K, L)."""
    is_none = np.array([label.strip().lower() == "none" for label in labels])
    real = np.where(is_none[None, :], -1, counts)
    dom = real.argmax(axis=1)
    if is_none.any():
        dom = np.where(real.max(axis=1) > 0, dom, int(np.flatnonzero(is_none)[0]))
    return dom.astype(np.int64)


def dominant_labels(
    labels: Sequence[str], *, object_ids: NDArray[np.integer], label_ids: NDArray[np.integer]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """Return per object (sorted ids): ids (K,), dominant label (K,), its share of points (K,).

    ``object_ids`` and ``label_ids`` (M,) per point; one bincount over (object, label) pairs.
    """
    num_labels = len(labels)
    oid = np.asarray(object_ids, dtype=np.int64)
    lid = np.clip(np.asarray(label_ids, dtype=np.int64), 0, num_labels - 1)
    ids, inv = np.unique(oid, return_inverse=True)
    if ids.size == 0:
        empty = np.zeros(0, np.int64)
        return empty, empty, np.zeros(0, np.float64)
    counts = np.bincount(inv * num_labels + lid, minlength=ids.size * num_labels)
    counts = counts.reshape(ids.size, num_labels)
    dom = dominant_ids(counts, labels)
    share = counts[np.arange(ids.size), dom] / np.maximum(counts.sum(axis=1), 1)
    return ids, dom, share


def summarize_object(
    *,
    object_id: int,
    points: NDArray[np.float32],
    scores: NDArray[np.float32],
    label_ids: NDArray[np.integer],
    labels: Sequence[str],
    sample_count: int,
    R_cam_object: NDArray[np.float64] | None = None,
    up_source: UpSource | None = None,
) -> ObjectPrediction:
    """Summarise one object: ``points`` (K, 3), ``scores`` (K, L), ``label_ids`` (K,).

    ``R_cam_object`` (3, 3) and ``up_source``: the object frame it was predicted in, if known.
    """
    n_labels = len(labels)
    counts = np.bincount(np.asarray(label_ids, np.int64), minlength=n_labels)[:n_labels]
    fraction = (counts / max(len(label_ids), 1)).astype(np.float32)
    max_score = (  # column by column, as the box below
        column_max(scores).astype(np.float32) if len(scores) else np.zeros(n_labels, np.float32)
    )
    best = int(dominant_ids(counts[None], labels)[0])
    return ObjectPrediction(
        id=int(object_id),
        centroid=points.mean(axis=0),
        # column by column: several times faster than an (N, 3) reduction along axis 0
        box_min=column_min(points),
        box_max=column_max(points),
        point_count=len(points),
        sample_count=int(sample_count),
        label_fraction=fraction,
        label_max_score=max_score,
        dominant_label=labels[best],
        dominant_fraction=float(fraction[best]),
        R_cam_object=R_cam_object,
        up_source=up_source,
    )
