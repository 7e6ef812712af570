"""Sample an object's points for the model, and carry the model's answers back to every point.

Farthest point sampling is fpsample's C++ QuickFPS (bucket KD-line), exact FPS from a start
it picks from ``start_idx=0`` (a row of its tree order, the same for the same cloud), so a run
is deterministic. The sample comes in "FPS order": its first ``FPS_PREFIX`` rows are a
greedy FPS selection order, so every prefix of them is itself an FPS sample and the networks
take their level centres as prefixes (:mod:`afford_logs.model.sampling` orders training clouds
with the same :func:`fps_order`). Mapping back gives each point of the cluster the values of
its nearest sampled point (one pykdtree KD-tree query over all points: C, OpenMP).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

NUM_POINTS = 2048
"""Points per object the model sees (OpenAD / OpenKD train and test on 2048)."""

FPS_PREFIX = 512
"""Centres of the first level of every backbone; later levels are prefixes of it."""

_QUICK_MIN_POINTS = 64  # QuickFPS's tree needs 2**h points; fewer take the plain loop (cheap)


def fps_order(
    points: NDArray[np.float32], n: int = FPS_PREFIX, *, quick: bool = False
) -> NDArray[np.int64]:
    """Return a permutation (N,) whose first ``min(n, N)`` rows are an FPS selection order.

    ``points`` (N, 3). The rest keep their input order. Starts at point 0 (deterministic;
    ``quick`` starts elsewhere, see below). ``quick``: by QuickFPS (bucket KD-line, height 3) instead of the plain O(n N) loop: 4-5x
    faster for an object of a few hundred to 2,000 points (0.5 against 2.7 ms for 512 of
    900). It is the same greedy rule but starts elsewhere: fpsample's KD-line variants take
    ``start_idx`` as a row of their internal tree order, so its first pick is some other row
    (always the same one for the same cloud), and the order is exact FPS from there. Training
    orders its clouds with the plain loop (a dataset's cached structure was made with it);
    infer's small objects take the quick one, as its large ones take QuickFPS already.
    """
    import fpsample

    num = points.shape[0]
    n = min(n, num)
    if n <= 1:
        return np.arange(num, dtype=np.int64)
    pts = np.ascontiguousarray(points, dtype=np.float32)
    if quick and num >= _QUICK_MIN_POINTS:
        picked = fpsample.bucket_fps_kdline_sampling(pts, n, h=3, start_idx=0)
    else:
        picked = fpsample.fps_sampling(pts, n, start_idx=0)
    first = np.asarray(picked, dtype=np.int64)
    # A cloud with fewer than n distinct points (a padded partial view, a small object) makes
    # FPS pick some rows twice; keep each row once, in selection order, so this stays a
    # permutation. The prefix is then filled by the remaining rows, duplicates of picked ones.
    _, keep = np.unique(first, return_index=True)
    first = first[np.sort(keep)]
    rest = np.ones(num, dtype=bool)
    rest[first] = False
    return np.concatenate([first, np.flatnonzero(rest)])


def farthest_point_sample(points: NDArray[np.float32], n: int = NUM_POINTS) -> NDArray[np.int64]:
    """Return ``n`` row indices of ``points`` (N, 3) chosen by farthest point sampling.

    The indices come in greedy FPS selection order (every prefix of them is itself an FPS
    sample, the first ``FPS_PREFIX`` included), which is the order the model's first level takes its
    centres from: pass ``fps_sorted=True`` to ``Predictor.predict``. When N <= n every row is
    taken once, the first of them in FPS order (as many as the prefix and the padding need),
    and the list is padded by repeating it from the start (the model needs exactly ``n``
    points). Raises ValueError on an empty set.
    """
    import fpsample

    pts = np.ascontiguousarray(points, np.float32).reshape(-1, 3)
    count = len(pts)
    if count == 0:
        raise ValueError("farthest_point_sample needs at least one point")
    if count <= n:
        # Every row is taken, each floor(n / count) times, and the first n % count rows of the
        # order once more; the network's centres are the first FPS_PREFIX rows. Both depend on
        # the FPS order's first max(min(FPS_PREFIX, count), n % count) rows only (greedy: a
        # shorter run is a prefix of a longer one), and the model's value at a point does not
        # depend on where it sits after them, so the rest keep their input order: 12.7 ms
        # less for 2,000 points (the whole O(count^2) order), nothing for a few hundred.
        return np.resize(fps_order(pts, max(min(FPS_PREFIX, count), n % count), quick=True), n)
    height = _quickfps_height(count)
    # QuickFPS returns its picks in selection order, which is a greedy FPS order of the picks
    # themselves (pick k is the farthest from picks 0..k-1 of the whole set, so of the picks
    # too): ordering the 2048 again (about 1.5 ms per object) gave back the same permutation.
    return np.asarray(fpsample.bucket_fps_kdline_sampling(pts, n, h=height, start_idx=0), np.int64)[
        :n
    ]


def _quickfps_height(count: int) -> int:
    """QuickFPS's KD-tree height for 2048 picks of ``count`` points: the fastest measured on
    depth-camera objects (one thread: 1.9 ms for 3,000 points at 4, 4.6 ms for 12,000 at 5,
    7.4 ms for 25,000 at 6, where 7 took 8.7, 15 ms for 74,000 at 7)."""
    if count < 5_000:
        return 4
    if count < 20_000:
        return 5
    return 6 if count < 50_000 else 7


def nearest_index(
    points_all: NDArray[np.float32], sampled_points: NDArray[np.float32]
) -> NDArray[np.int64]:
    """Return, for each row of ``points_all`` (N, 3), the row of its nearest ``sampled_points`` (S, 3).

    pykdtree's KD-tree in float32: 1.7x faster than open3d's for 20,000 points against 2,048
    (5.7 vs 9.7 ms on one thread) with the same rows, and 1 ms to import instead of open3d's
    0.7 s, which every infer run and batch worker paid (:mod:`afford_logs.geometry.kdtree`).
    """
    from afford_logs.geometry.kdtree import kd_tree

    query = np.ascontiguousarray(points_all, np.float32).reshape(-1, 3)
    ref = np.ascontiguousarray(sampled_points, np.float32).reshape(-1, 3)
    if len(ref) == 0:
        raise ValueError("nearest_index needs at least one sampled point")
    if len(query) == 0:
        return np.zeros(0, np.int64)
    _, idx = kd_tree(ref).query(query, k=1)
    return np.asarray(idx, np.int64).reshape(-1)


def nearest_sample(points: NDArray[np.float32], sample: NDArray[np.int64]) -> NDArray[np.int64]:
    """For each row of ``points`` (N, 3), the position in ``sample`` (S,) of its nearest sampled
    point, where ``sample`` are rows of ``points`` (as :func:`farthest_point_sample` gives).

    When every row is sampled (an object of at most S points, its sample padded by repeating
    it) each point is its own nearest, and it takes its first copy in FPS order: no search,
    and the same copy whatever the KD-tree (between exact copies a search picks any). Larger
    objects: :func:`nearest_index`.
    """
    rows = np.asarray(sample, np.int64).reshape(-1)
    count = len(np.asarray(points).reshape(-1, 3))
    if len(rows) >= count:
        taken, first = np.unique(rows, return_index=True)
        if len(taken) == count:  # every row 0..count-1 is in the sample
            return first.astype(np.int64)
    pts = np.asarray(points, np.float32).reshape(-1, 3)
    from afford_logs.geometry.localize import take_rows

    return nearest_index(pts, take_rows(pts, rows))


def propagate_to_points(
    points_all: NDArray[np.float32], sampled_points: NDArray[np.float32], values: NDArray
) -> NDArray:
    """Give every point (N, 3) the ``values`` (S, ...) of its nearest sampled point (S, 3)."""
    vals = np.asarray(values)
    if len(vals) != len(np.asarray(sampled_points).reshape(-1, 3)):
        raise ValueError(f"values has {len(vals)} rows, sampled_points has {len(sampled_points)}")
    return vals[nearest_index(points_all, sampled_points)]
