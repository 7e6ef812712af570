"""Depth images -> points in the camera optical frame (x right, y down, z forward), vectorised.

The per-pixel ray grid depends only on the intrinsics and is cached, so a 640x480 frame costs
one mask, two gathers and two multiplies (about 1.5 ms).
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
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Return the (H*W,) float32 x/z and y/z of every pixel, row-major, as two arrays.

    Two contiguous columns rather than one (H*W, 2) grid: gathering and scaling each is about
    6x faster than the strided (N, 2) gather and the (N, 3) writes.
    """
    u = ((np.arange(width, dtype=np.float64) - cx) / fx).astype(np.float32)
    v = ((np.arange(height, dtype=np.float64) - cy) / fy).astype(np.float32)
    x_over_z = np.broadcast_to(u[None, :], (height, width)).reshape(-1).copy()
    y_over_z = np.broadcast_to(v[:, None], (height, width)).reshape(-1).copy()
    x_over_z.setflags(write=False)
    y_over_z.setflags(write=False)
    return x_over_z, y_over_z


def deproject_columns(
    depth_m: NDArray[np.float32], intrinsics: Intrinsics
) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32], NDArray[np.int64]]:
    """Return (x (N,), y (N,), z (N,), pixel_index (N,)) of the valid pixels, as :func:`deproject`.

    Contiguous columns, for callers that pack them into their own layout (a PointCloud2).
    """
    depth = np.asarray(depth_m, dtype=np.float32)
    h, w = depth.shape
    flat = depth.reshape(-1)
    index = np.flatnonzero(flat > 0)  # NaN > 0 is False; +inf is excluded below
    z = flat[index]
    finite = np.isfinite(z)
    if not finite.all():
        index, z = index[finite], z[finite]
    x_over_z, y_over_z = _rays(
        w, h, float(intrinsics.fx), float(intrinsics.fy), float(intrinsics.cx), float(intrinsics.cy)
    )
    x = x_over_z[index]
    x *= z
    y = y_over_z[index]
    y *= z
    return x, y, z, index.astype(np.int64, copy=False)


def deproject(
    depth_m: NDArray[np.float32], intrinsics: Intrinsics
) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """Return (points (N, 3) float32, pixel_index (N,) int64) of the valid pixels.

    Valid: finite and > 0. ``pixel_index`` is the flat row-major index into ``depth_m``.
    Distortion is ignored (RealSense depth streams are rectified).
    """
    x, y, z, index = deproject_columns(depth_m, intrinsics)
    points = np.empty((len(index), 3), dtype=np.float32)
    points[:, 0], points[:, 1], points[:, 2] = x, y, z
    return points, index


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
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    flat, ok = color_pixels(
        np.ascontiguousarray(pts[:, 0]),
        np.ascontiguousarray(pts[:, 1]),
        np.ascontiguousarray(pts[:, 2]),
        color_shape=color.shape[:2],
        color_intrinsics=color_intrinsics,
        T_color_depth=T_color_depth,
    )
    out = np.take(np.ascontiguousarray(color[:, :, :3]).reshape(-1, 3), flat, axis=0)
    out[~ok] = fill
    return out


def color_pixels(
    x: NDArray[np.float32],
    y: NDArray[np.float32],
    z: NDArray[np.float32],
    *,
    color_shape: tuple[int, int],
    color_intrinsics: Intrinsics,
    T_color_depth: NDArray[np.float64] | None,
) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """Return the flat colour-image pixel (N,) of depth-frame points and whether it exists (N,).

    ``x``, ``y``, ``z`` (N,) float32 columns. A pixel that does not exist is 0 (so the index
    is always valid: the caller overwrites those points). float32 throughout, in-place
    where it can (300k points per 640x480 frame).
    """
    if T_color_depth is not None:
        # nine scaled adds instead of a (N, 3) @ (3, 3) matmul: BLAS is slow (and threads)
        # for an inner dimension of 3
        T = np.asarray(T_color_depth, dtype=np.float32)
        tmp = np.empty_like(z)
        cols = []
        for i in range(3):
            c = np.multiply(x, T[i, 0])
            c += np.multiply(y, T[i, 1], out=tmp)
            c += np.multiply(z, T[i, 2], out=tmp)
            c += T[i, 3]
            cols.append(c)
        x, y, z = cols
    h, w = color_shape
    ok = z > 1e-6
    # z <= 1e-6 makes inf and nan below: those points are not ok, their pixel is set to 0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        inv_z = np.divide(np.float32(1.0), z)
        # floor(x + 0.5): nearest pixel
        u = np.multiply(x, inv_z)
        u *= np.float32(color_intrinsics.fx)
        u += np.float32(color_intrinsics.cx + 0.5)
        np.floor(u, out=u)
        v = np.multiply(y, inv_z)
        v *= np.float32(color_intrinsics.fy)
        v += np.float32(color_intrinsics.cy + 0.5)
        np.floor(v, out=v)
    # a colour image whose size differs from its camera_info: clip to what exists
    ok &= u >= 0
    ok &= u < min(w, color_intrinsics.width)
    ok &= v >= 0
    ok &= v < min(h, color_intrinsics.height)
    if h * w <= 2**24:
        # the flat pixel v * w + u in float32 is exact (integers up to 2**24; 4K has 8.3 M
        # pixels): one conversion instead of two and an int64 multiply-add
        v[~ok] = 0.0
        u[~ok] = 0.0
        v *= np.float32(w)
        v += u
        return v.astype(np.int64), ok
    flat = np.where(ok, v, 0).astype(np.int64)
    flat *= w
    flat += np.where(ok, u, 0).astype(np.int64)
    return flat, ok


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
