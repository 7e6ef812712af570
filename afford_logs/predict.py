"""Run the affordance model on one object point cloud file and write per-point answers.

Any number of points at any scale, in any frame whose up is known (``up``, z by default): the
cloud is turned z-up (the object frame the model is trained in), sampled to 2048 points by
farthest point sampling, normalised as in training (centroid, unit sphere), scored for the
query labels, and
every input point gets the scores of its nearest sampled point. Output by suffix: ``.npz``
(``label_ids`` (N,), ``scores`` (N, L), ``labels`` (L,), in input order) or ``.ply`` (the
points coloured by label, with ``label_id`` and ``score`` per vertex).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.errors import OutputError
from afford_logs.labels import color_of, parse_labels

OUTPUT_SUFFIXES: tuple[str, ...] = (".npz", ".ply")


def predict_cloud_file(
    *,
    src: str | Path,
    out: str | Path,
    labels: str | Sequence[str] = "grasp, contain, cut, none",
    model: str | Path | None = None,
    device: str = "cpu",
    clip_checkpoint: str | Path | None = None,
    force: bool = False,
    up: str | Sequence[float] = (0.0, 0.0, 1.0),
) -> dict[str, Any]:
    """Predict affordances for every point of ``src`` and write ``out``; return a summary.

    ``up``: the cloud's up direction, three numbers or ``"x,y,z"`` text (the cloud is turned
    z-up, the frame the model knows: see :meth:`Predictor.predict_points`). The output has one
    row per input row, in order: a point with a nan or inf coordinate gets label ``none`` and
    score 0. The summary has ``points`` (N), ``nonfinite`` (how many such points), ``labels``,
    ``up`` and ``shares`` (fraction of points per label). Raises ConfigError on a bad ``up``.
    """
    from afford_logs.atomic import atomic_output
    from afford_logs.geometry.cloud_io import read_cloud, write_colored_ply
    from afford_logs.model.runtime import load_inference_predictor

    src, out = Path(src), Path(out)
    if out.suffix.lower() not in OUTPUT_SUFFIXES:
        raise OutputError(f"output {out.name}: use a .npz or .ply file name")
    query = parse_labels(labels if isinstance(labels, str) else list(labels))
    up_vec = parse_up(up)
    points = read_cloud(src, finite_only=False)  # (N, 3), every row of the file
    # rows with a nan / inf coordinate cannot be scored; they keep their place in the output
    # (label none, score 0) so that row i of the output is row i of the input
    finite = np.isfinite(points).all(axis=1)
    predictor = load_inference_predictor(model, device=device, clip_checkpoint=clip_checkpoint)
    prediction = predictor.predict_points(points[finite], query, up=up_vec)
    none_id = query.index("none") if "none" in query else len(query) - 1
    scores = np.zeros((len(points), len(query)), np.float32)  # (N, L)
    scores[finite] = prediction.scores
    label_ids = np.full(len(points), none_id, np.int64)  # (N,)
    label_ids[finite] = prediction.label_ids
    with atomic_output(out, force=force, inputs=[src]) as tmp:
        with open(tmp, "wb") as fh:
            if out.suffix.lower() == ".npz":
                np.savez(fh, label_ids=label_ids, scores=scores, labels=np.array(query))
            else:
                palette = np.array([color_of(lab, i) for i, lab in enumerate(query)], np.uint8)
                write_colored_ply(
                    fh,
                    points,
                    palette[label_ids],
                    label_ids=label_ids,
                    scores=scores[np.arange(len(points)), label_ids],
                )
    counts = np.bincount(label_ids, minlength=len(query))
    return {
        "src": src.name,
        "out": str(out),
        "points": int(len(points)),
        "nonfinite": int((~finite).sum()),
        "labels": query,
        "up": [float(v) for v in up_vec],
        "shares": {lab: float(c) / len(points) for lab, c in zip(query, counts, strict=True)},
    }


def parse_up(up: str | Sequence[float]) -> NDArray[np.float64]:
    """Return ``up`` ("x,y,z" or three numbers) as a unit vector (3,); ConfigError when bad."""
    from afford_logs.errors import ConfigError
    from afford_logs.geometry.frame import unit_vector

    try:
        values = [float(v) for v in (up.split(",") if isinstance(up, str) else up)]
        return unit_vector(values, what="--up")
    except ValueError as err:
        raise ConfigError(
            f"--up {up if isinstance(up, str) else ','.join(map(str, up))!r}: give three "
            "numbers x,y,z, not all zero (the direction away from what the object stands on)"
        ) from err


def class_id_predictor(
    *,
    model: str | Path | None = None,
    labels: str = "seen",
    device: str = "cpu",
) -> Callable[[NDArray[np.float32]], NDArray[np.int64]]:
    """Load a checkpoint once; return a function from clouds to class ids, as ``eval`` scores.

    ``model``: a checkpoint, or None for the shipped default. ``labels``: ``seen``,
    ``synonyms``, ``held-out`` or a label file (:func:`afford_logs.evaluate.resolve_label_set`):
    the 19 query words in class order, so the arg-max is an index into ``AFFORDANCES``. The
    function maps normalised clouds (B, N, 3) to (B, N) int64 class ids.
    """
    from afford_logs.evaluate import resolve_label_set
    from afford_logs.model.predictor import load_predictor

    _, query = resolve_label_set(labels)
    predictor = load_predictor(model, device=device)

    def predict_ids(points: NDArray[np.float32]) -> NDArray[np.int64]:
        return predictor.predict(points, query).argmax(axis=-1).astype(np.int64)  # (B, N)

    return predict_ids
