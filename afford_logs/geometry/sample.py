"""Sample an object's points for the model, and carry the model's answers back to every point.

Farthest point sampling is fpsample's C++ QuickFPS (bucket KD-line), started at row 0 so a
run is deterministic. Normalisation is the training one (OpenAD: centre on the centroid, scale
to the unit sphere). Mapping back gives each point of the cluster the values of its nearest
sampled point (an open3d KD-tree query, vectorised over all points).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

NUM_POINTS = 2048
FPS_PREFIX = 512  # centres of the model's first level (afford_logs.model.sampling)


def farthest_point_sample(
    points: NDArray[np.float32], n: int = NUM_POINTS, *, ordered_prefix: int = FPS_PREFIX
) -> NDArray[np.int64]:
    """Return ``n`` row indices of ``points`` (N, 3) chosen by farthest point sampling.

    The first ``ordered_prefix`` indices come in greedy FPS selection order (every prefix of
    them is itself an FPS sample), which is the order the model's first level takes its
    centres from: pass ``fps_sorted=True`` to ``Predictor.predict``. When N < n every row is
    taken once, in FPS order, and the list is padded by repeating it from the start (the model
    needs exactly ``n`` points). Raises ValueError on an empty set.
    """
    import fpsample

    pts = np.ascontiguousarray(points, np.float32).reshape(-1, 3)
    count = len(pts)
    if count == 0:
        raise ValueError("farthest_point_sample needs at least one point")
    if count <= n:
        order = _fps_order(pts, count)
        return np.resize(order, n)
    height = 5 if count < 20_000 else 7
    idx = np.asarray(fpsample.bucket_fps_kdline_sampling(pts, n, h=height, start_idx=0), np.int64)
    return idx[_fps_order(pts[idx], ordered_prefix)]


def _fps_order(points: NDArray[np.float32], prefix: int) -> NDArray[np.int64]:
    """Return a permutation of the rows whose first ``prefix`` rows are a greedy FPS order."""
    import fpsample

    count = len(points)
    prefix = min(prefix, count)
    if prefix <= 1:
        return np.arange(count, dtype=np.int64)
    first = np.asarray(fpsample.fps_sampling(points, prefix, start_idx=0), np.int64)
    rest = np.ones(count, bool)
    rest[first] = False
    return np.concatenate([first, np.flatnonzero(rest)])


def normalize_sample(
    points: NDArray[np.float32],
) -> tuple[NDArray[np.float32], NDArray[np.float32], float]:
    """Normalise sampled points (S, 3) exactly as the training data; return (points, centroid, scale)."""
    from afford_logs.geometry.normalize import normalize_points

    return normalize_points(points)


def sample_object(
    points: NDArray[np.float32], n: int = NUM_POINTS
) -> tuple[NDArray[np.int64], NDArray[np.float32]]:
    """FPS ``n`` rows of an object's points (N, 3); return (sample_index (n,), normalised (n, 3))."""
    idx = farthest_point_sample(points, n)
    normalised, _, _ = normalize_sample(np.asarray(points, np.float32)[idx])
    return idx, normalised


def nearest_index(
    points_all: NDArray[np.float32], sampled_points: NDArray[np.float32]
) -> NDArray[np.int64]:
    """Return, for each row of ``points_all`` (N, 3), the row of its nearest ``sampled_points`` (S, 3)."""
    import open3d as o3d

    query = np.ascontiguousarray(points_all, np.float32).reshape(-1, 3)
    ref = np.ascontiguousarray(sampled_points, np.float32).reshape(-1, 3)
    if len(ref) == 0:
        raise ValueError("nearest_index needs at least one sampled point")
    if len(query) == 0:
        return np.zeros(0, np.int64)
    nns = o3d.core.nns.NearestNeighborSearch(o3d.core.Tensor.from_numpy(ref))
    nns.knn_index()
    idx, _ = nns.knn_search(o3d.core.Tensor.from_numpy(query), 1)
    return idx.numpy().reshape(-1).astype(np.int64)


def propagate_to_points(
    points_all: NDArray[np.float32], sampled_points: NDArray[np.float32], values: NDArray
) -> NDArray:
    """Give every point (N, 3) the ``values`` (S, ...) of its nearest sampled point (S, 3)."""
    vals = np.asarray(values)
    if len(vals) != len(np.asarray(sampled_points).reshape(-1, 3)):
        raise ValueError(f"values has {len(vals)} rows, sampled_points has {len(sampled_points)}")
    return vals[nearest_index(points_all, sampled_points)]
