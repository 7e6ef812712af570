"""Unit-sphere normalisation of point clouds, the way OpenAD feeds its models.

OpenAD subtracts the centroid (the mean of the points, not the bounding-box centre) and divides
by the largest distance of a point to it, so every cloud fits the unit sphere and touches it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def normalize_points(
    points: ArrayLike,
) -> tuple[NDArray[np.float32], NDArray[np.float32], float]:
    """Centre (N, 3) points on their mean and scale them into the unit sphere.

    Returns the normalised points (N, 3) float32, the centroid (3,) float32 and the scale (the
    largest distance to the centroid) as a float. A cloud whose points all coincide gets scale
    1.0, so the result is finite.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        raise ValueError(f"points must have shape (N, 3) with N > 0, got {p.shape}")
    centroid = p.mean(axis=0)
    centred = p - centroid
    scale = float(np.sqrt((centred**2).sum(axis=1)).max())
    if not np.isfinite(scale) or scale <= 0.0:
        scale = 1.0
    return (centred / scale).astype(np.float32), centroid.astype(np.float32), scale


def denormalize_points(points: ArrayLike, centroid: ArrayLike, scale: float) -> NDArray[np.float32]:
    """Undo :func:`normalize_points`: ``points * scale + centroid`` as (N, 3) float32."""
    p = np.asarray(points, dtype=np.float64)
    return (p * float(scale) + np.asarray(centroid, dtype=np.float64)).astype(np.float32)
