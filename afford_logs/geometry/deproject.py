"""Depth images -> points in the camera optical frame (x right, y down, z forward), vectorised.

The per-pixel ray grid depends only on the intrinsics and is cached, so a 640x480 frame costs
one multiply and one mask.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.types import Intrinsics


@lru_cache(maxsize=16)
def _rays(
    width: int, height: int, fx: float, fy: float, cx: float, cy: float
) -> NDArray[np.float32]:
    """Return the (H*W, 2) float32 grid of (x/z, y/z) per pixel, row-major."""
    u = (np.arange(width, dtype=np.float64) - cx) / fx
    v = (np.arange(height, dtype=np.float64) - cy) / fy
    grid = np.empty((height, width, 2), dtype=np.float32)
    grid[:, :, 0] = u[None, :]
    grid[:, :, 1] = v[:, None]
    grid.setflags(write=False)
    return grid.reshape(-1, 2)


def deproject(
    depth_m: NDArray[np.float32], intrinsics: Intrinsics
) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """Return (points (N, 3) float32, pixel_index (N,) int64) of the valid pixels.

    Valid: finite and > 0. ``pixel_index`` is the flat row-major index into ``depth_m``.
    Distortion is ignored (RealSense depth streams are rectified).
    """
    depth = np.asarray(depth_m, dtype=np.float32)
    h, w = depth.shape
    flat = depth.reshape(-1)
    index = np.flatnonzero(flat > 0)  # NaN > 0 is False; +inf is excluded below
    z = flat[index]
    finite = np.isfinite(z)
    if not finite.all():
        index, z = index[finite], z[finite]
    rays = _rays(
        w, h, float(intrinsics.fx), float(intrinsics.fy), float(intrinsics.cx), float(intrinsics.cy)
    )
    points = np.empty((len(index), 3), dtype=np.float32)
    points[:, :2] = rays[index] * z[:, None]
    points[:, 2] = z
    return points, index.astype(np.int64, copy=False)


def project(
    points: NDArray[np.float32], intrinsics: Intrinsics
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]]:
    """Return pixel columns, rows and an in-image mask of points (N, 3) in a camera frame."""
    pts = np.asarray(points, dtype=np.float64)
    z = pts[:, 2]
    ok = z > 1e-6
    safe_z = np.where(ok, z, 1.0)
    u = np.rint(pts[:, 0] / safe_z * intrinsics.fx + intrinsics.cx).astype(np.int64)
    v = np.rint(pts[:, 1] / safe_z * intrinsics.fy + intrinsics.cy).astype(np.int64)
    ok &= (u >= 0) & (u < intrinsics.width) & (v >= 0) & (v < intrinsics.height)
    return u, v, ok


def colorize(
    points: NDArray[np.float32],
    *,
    color: NDArray[np.uint8],
    color_intrinsics: Intrinsics,
    T_color_depth: NDArray[np.float64] | None,
    fill: tuple[int, int, int] = (0, 0, 0),
) -> NDArray[np.uint8]:
    """Return (N, 3) uint8 colours of depth-frame points by projecting into the colour image.

    ``T_color_depth`` (4, 4) maps depth optical frame points into the colour optical frame
    (identity when None). Points outside the colour image get ``fill``.
    """
    pts = np.asarray(points, dtype=np.float32)
    x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
    if T_color_depth is not None:
        # nine scaled adds instead of a (N, 3) @ (3, 3) matmul: BLAS is slow (and threads)
        # for an inner dimension of 3
        T = np.asarray(T_color_depth, dtype=np.float32)
        x, y, z = (
            T[i, 0] * pts[:, 0] + T[i, 1] * pts[:, 1] + T[i, 2] * pts[:, 2] + T[i, 3]
            for i in range(3)
        )
    h, w = color.shape[:2]
    ok = z > 1e-6
    inv_z = np.divide(1.0, z, out=np.zeros_like(z), where=ok)
    # floor(x + 0.5): nearest pixel; float32 throughout (300k points per 640x480 frame)
    u = np.floor(
        x * inv_z * np.float32(color_intrinsics.fx) + np.float32(color_intrinsics.cx + 0.5)
    )
    v = np.floor(
        y * inv_z * np.float32(color_intrinsics.fy) + np.float32(color_intrinsics.cy + 0.5)
    )
    # a colour image whose size differs from its camera_info: clip to what exists
    ok &= (
        (u >= 0)
        & (u < min(w, color_intrinsics.width))
        & (v >= 0)
        & (v < min(h, color_intrinsics.height))
    )
    flat = v.astype(np.int64) * w + u.astype(np.int64)
    out = np.empty((len(pts), 3), dtype=np.uint8)
    out[:] = fill
    out[ok] = np.take(np.ascontiguousarray(color[:, :, :3]).reshape(-1, 3), flat[ok], axis=0)
    return out


def voxel_downsample(
    points: NDArray[np.float32], voxel_m: float, *extra: NDArray[Any]
) -> tuple[NDArray[Any], ...]:
    """Keep one point per voxel of edge ``voxel_m`` (the first in input order), and its extras.

    Returns ``(points, *extra)`` subsampled with the same rows, in input order. Vectorised with
    ``np.unique(return_index=True)`` over integer voxel keys.
    """
    if voxel_m <= 0:
        raise ValueError(f"voxel size must be > 0, got {voxel_m}")
    pts = np.asarray(points)
    if len(pts) == 0:
        return (pts, *extra)
    keys = np.floor(pts / voxel_m).astype(np.int64)
    keys -= keys.min(axis=0)
    span = keys.max(axis=0) + 1
    flat = (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]
    _, first = np.unique(flat, return_index=True)
    first.sort()
    return (pts[first], *(np.asarray(e)[first] for e in extra))
