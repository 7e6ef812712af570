"""The student network's neighbourhoods of one cloud, from pykdtree's KD-trees (numpy only).

What :meth:`afford_logs.model.student.StudentNet.structure_kdtree` gives the forward pass at
inference, cloud by cloud: the k nearest points of each level's centres (the centres are a
prefix of the FPS-ordered cloud) and the 3-NN interpolation of each decoder step. Kept free
of torch so that infer's geometry worker process (:mod:`afford_logs.geometry.workers`)
computes it with the crops, off the model's thread.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

Levels = tuple[tuple[int, int], ...]
"""(centres, neighbours) per abstraction level, as the backbone's config has them."""


def cloud_structure(
    cloud: NDArray[np.floating], levels: Sequence[tuple[int, int]]
) -> dict[str, NDArray]:
    """Neighbourhoods of one FPS-ordered cloud (N, 3), in float64 (exact distances).

    ``knn{i}`` (S_{i+1}, K_i) int64 rows; ``up{i}.idx`` (N_{l-1}, k) int64 and ``up{i}.w``
    (N_{l-1}, k) float32 inverse squared distance weights summing to 1 (k = min(3, S_l)),
    decoder step i from level l = len(levels) - i to the one before.
    """
    from afford_logs.geometry.kdtree import kd_tree, single_thread

    pts = np.asarray(cloud, np.float64).reshape(-1, 3)
    sizes = [len(pts)]
    for npoint, _ in levels:
        sizes.append(min(npoint, sizes[-1]))
    ks = [min(k, sizes[i]) for i, (_, k) in enumerate(levels)]
    out: dict[str, NDArray] = {}
    with single_thread():  # one pinning of OpenMP for the cloud's queries
        trees = [kd_tree(pts[:size]) for size in sizes]
        for i, k in enumerate(ks):
            rows = trees[i].query(pts[: sizes[i + 1]], k)[1]
            out[f"knn{i}"] = np.asarray(rows, np.int64).reshape(sizes[i + 1], k)
            lvl = len(ks) - i  # decoder step i: level lvl - 1's points from level lvl's
            near = min(3, sizes[lvl])
            dd, jj = trees[lvl].query(pts[: sizes[lvl - 1]], near)
            dd = np.asarray(dd).astype(np.float32).reshape(sizes[lvl - 1], near)
            w = 1.0 / (dd * dd + 1e-8)  # inverse squared distance, float32 (as structure())
            out[f"up{i}.idx"] = np.asarray(jj, np.int64).reshape(sizes[lvl - 1], near)
            out[f"up{i}.w"] = w / w.sum(-1, keepdims=True)
    return out


def stack_structures(clouds: Sequence[dict[str, NDArray]]) -> dict[str, NDArray]:
    """The batch (B, ...) of ``clouds``' :func:`cloud_structure`, key by key."""
    return {name: np.stack([c[name] for c in clouds]) for name in clouds[0]}
