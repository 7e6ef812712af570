"""Where synthetic objects go on a table: box meshes, footprints and their overlap test.

The scene builder (:mod:`afford_logs.data.scenes`) places each object at a random yaw and
position on the table and keeps the placement when its rotated bounding rectangle clears every
other by a margin (a separating-axis test), so the objects' point clusters stay apart.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from afford_logs.data.primitives import rot_z
from afford_logs.data.shapes import ShapeMesh


def box_mesh(
    size: tuple[float, float, float], center: tuple[float, float, float]
) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
    """Return vertices (8, 3) and outward-wound triangles (12, 3) of an axis-aligned box."""
    corners = np.array(
        [[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=np.float64
    )
    vertices = (corners - 0.5) * np.asarray(size) + np.asarray(center)
    tris = np.array(
        [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
         [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]],
        dtype=np.int32,
    )  # fmt: skip
    return vertices, tris


def footprint(shape: ShapeMesh, yaw: float, xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the (4, 2) corners of the shape's rotated xy bounding rectangle at ``xy``."""
    lo, hi = shape.vertices[:, :2].min(axis=0), shape.vertices[:, :2].max(axis=0)
    rect = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    return rect @ rot_z(yaw)[:2, :2].T + xy


def rects_overlap(a: NDArray[np.float64], b: NDArray[np.float64], margin: float) -> bool:
    """Separating-axis test of two convex quads (4, 2), with a clearance of ``margin``."""
    for quad in (a, b):
        edges = np.roll(quad, -1, axis=0) - quad
        axes = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        pa, pb = a @ axes.T, b @ axes.T  # (4, 4): corner x axis
        if np.any(
            (pa.max(axis=0) + margin < pb.min(axis=0)) | (pb.max(axis=0) + margin < pa.min(axis=0))
        ):
            return False
    return True
