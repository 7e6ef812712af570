"""Test helper: a FramePrediction from per-point arrays, objects summarised as infer does."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from afford_logs.summary import summarize_object
from afford_logs.types import FramePrediction


def make_prediction(
    *,
    points: np.ndarray,
    object_ids: np.ndarray,
    scores: np.ndarray,
    labels: Sequence[str],
    **header: Any,
) -> FramePrediction:
    """``points`` (M, 3), ``object_ids`` (M,), ``scores`` (M, L); labels = arg-max of scores.

    ``header``: the other fields of FramePrediction (frame 0 at time 0 when not given).
    """
    label_ids = scores.argmax(axis=1)
    objects = tuple(
        summarize_object(
            object_id=int(k),
            points=points[object_ids == k],
            scores=scores[object_ids == k],
            label_ids=label_ids[object_ids == k],
            labels=labels,
            sample_count=int((object_ids == k).sum()),
        )
        for k in dict.fromkeys(object_ids.tolist())  # in order of first appearance
    )
    defaults = {"frame_index": 0, "stamp_ns": 0, "log_time_ns": 0, "frame_id": "camera"}
    return FramePrediction(
        labels=tuple(labels), objects=objects, points=points, object_ids=object_ids,
        affordance_ids=label_ids, scores=scores, **(defaults | header),
    )  # fmt: skip
