"""FPS ordering of input clouds (data pipeline side; numpy + the C++ ``fpsample``).

The backbones take clouds in "FPS order": the first ``m`` points are the farthest point sample
of size ``m`` (a greedy FPS selection order has this property for every prefix), so a network
takes its level centres as prefixes instead of sampling in the forward pass. Ordering a 2048
point cloud for 512 centres costs about 2.5 ms in C++; training orders every cloud once.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FPS_PREFIX = 512
"""Centres of the first level of every backbone; later levels are prefixes of it."""


def fps_order(points: NDArray[np.float32], n: int = FPS_PREFIX) -> NDArray[np.int64]:
    """Return a permutation (N,) whose first ``min(n, N)`` rows are an FPS selection order.

    ``points`` (N, 3). The rest keep their input order. Starts at point 0 (deterministic).
    """
    import fpsample

    num = points.shape[0]
    n = min(n, num)
    if n <= 1:
        return np.arange(num, dtype=np.int64)
    first = np.asarray(
        fpsample.fps_sampling(np.ascontiguousarray(points, dtype=np.float32), n, start_idx=0),
        dtype=np.int64,
    )
    # A cloud with fewer than n distinct points (a padded partial view, a small object) makes
    # FPS pick some rows twice; keep each row once, in selection order, so this stays a
    # permutation. The prefix is then filled by the remaining rows, duplicates of picked ones.
    _, keep = np.unique(first, return_index=True)
    first = first[np.sort(keep)]
    rest = np.ones(num, dtype=bool)
    rest[first] = False
    return np.concatenate([first, np.flatnonzero(rest)])


def fps_order_batch(points: NDArray[np.float32], n: int = FPS_PREFIX) -> NDArray[np.int64]:
    """Return (B, N) permutations, :func:`fps_order` per cloud of ``points`` (B, N, 3)."""
    return (
        np.stack([fps_order(p, n) for p in points]) if len(points) else np.zeros((0, 0), np.int64)
    )
