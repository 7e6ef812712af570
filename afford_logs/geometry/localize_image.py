"""Find the objects of a depth frame on its pixel grid (``Localizer.IMAGE``, the default).

A depth frame is an organised cloud: neighbouring pixels are neighbouring rays, so objects
are found by connected components on the image instead of a 3D neighbour search. The steps:

1. The structure planes (table, floor, walls) are fitted as by the DBSCAN localizer
   (:func:`~afford_logs.geometry.localize.structure_planes`: seeded RANSAC, least-squares
   refinement, the structure test) but on ``plane_voxel_m`` (2 cm) voxels of a pixel
   subgrid (every ``plane_stride``-th pixel of every ``plane_stride``-th row): a few
   thousand voxels describe a plane as well as all of them, at a tenth of the cost.
2. Every valid pixel off the planes' noise bands and on the camera's side of the support is
   foreground.
3. Foreground pixels are joined to their 8 neighbours when their depths differ by less than
   ``cluster_eps_m`` (DBSCAN's distance: the 3D gap between neighbouring rays is about their
   depth step), and the objects are the connected components of that pixel
   graph (scipy.sparse.csgraph): an object in front of another (or of a wall's leftovers) is
   cut from it by the depth step between them.
4. Fragment merging (on 1 cm voxels of the object pixels, repeated so that pieces chain as
   DBSCAN's neighbourhoods do), the size / extent filters and the choice of support are the
   DBSCAN localizer's; the result is the same
   :class:`~afford_logs.geometry.localize.Localization`.

Everything is numpy and scipy (C); no per-point Python.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from afford_logs.geometry.localize import (
    Localization,
    LocalizeConfig,
    PixelGrid,
    merge_fragments,
    objects_from_labels,
    off_structure,
    structure_planes,
    valid_mask,
    voxelize,
)
from afford_logs.geometry.support import with_support

# The 8-neighbourhood as (row, column) offsets, one of each opposite pair: each pixel pair is
# compared once, from its first pixel.
_HALF_NEIGHBOURS = ((0, 1), (1, -1), (1, 0), (1, 1))
_RING2 = tuple((dr, dc) for dr in range(-2, 3) for dc in range(-2, 3) if max(abs(dr), abs(dc)) == 2)
_PLANE_SHORTLIST = 32  # RANSAC candidates scored on the whole probe (of 300)
_MERGE_ROUNDS = 6  # a chain of pieces joins one piece per round


def localize_image(
    points_cam: NDArray[np.float32], *, grid: PixelGrid, config: LocalizeConfig
) -> Localization:
    """Find the objects of ``points_cam`` (N, 3) and their support on the pixel ``grid``."""
    cfg = config
    pts = np.asarray(points_cam, np.float32).reshape(-1, 3)
    pixel = np.asarray(grid.index, np.int64).reshape(-1)
    if len(pixel) != len(pts):
        raise ValueError(f"grid has {len(pixel)} pixels for {len(pts)} points")
    height, width = (int(v) for v in grid.shape)
    keep = valid_mask(pts, cfg)
    if np.count_nonzero(keep) < cfg.min_points:
        return Localization(objects=())
    row_of_pixel = np.full(height * width, -1, np.int64)
    row_of_pixel[pixel] = np.arange(len(pts))

    stride = max(1, int(cfg.plane_stride))
    probe = row_of_pixel.reshape(height, width)[::stride, ::stride].reshape(-1)
    probe = probe[probe >= 0]
    voxels, _ = voxelize(pts[probe[keep[probe]]], cfg.plane_voxel_m)
    planes = structure_planes(voxels, cfg, shortlist=_PLANE_SHORTLIST)
    removed = [plane for plane, _ in planes]
    keep &= off_structure(pts, planes, cfg)
    fg_rows = np.flatnonzero(keep)
    if fg_rows.size < cfg.min_points:
        return with_support((), removed, pts, cfg)

    depth = np.zeros(height * width, np.float32)  # foreground depth, 0 elsewhere
    depth[pixel[fg_rows]] = pts[fg_rows, 2]
    labels = _components(depth.reshape(height, width), cfg).reshape(-1)
    point_label = labels[pixel[fg_rows]].astype(np.int64) - 1
    point_label = _merge(pts[fg_rows], point_label, cfg)
    objects = objects_from_labels(pts[fg_rows], fg_rows, point_label, cfg)
    return with_support(objects, removed, pts, cfg)


def _components(depth: NDArray[np.float32], config: LocalizeConfig) -> NDArray[np.int32]:
    """Label (H, W) the regions of ``depth`` > 0 joined across no depth step; 0 is none.

    Two 8-neighbours are joined when their depths differ by less than ``cluster_eps_m``; the
    regions are the connected components of that pixel graph (scipy's, in C). Regions that
    come within two pixels of each other at such a depth difference are joined too: DBSCAN's
    neighbourhood reaches past a missing pixel or a one-pixel step, so does this.
    """
    labels = np.zeros(depth.shape, np.int32)
    rows, cols = np.flatnonzero(depth.any(axis=1)), np.flatnonzero(depth.any(axis=0))
    if rows.size == 0:
        return labels
    box = slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1)  # where the work is
    z = depth[box]
    fg = z > 0
    count = int(np.count_nonzero(fg))
    node = np.full(z.shape, -1, np.int64)  # graph node of each foreground pixel
    node[fg] = np.arange(count)
    component = _connected(node, z, count, config.cluster_eps_m)
    region = np.full(z.shape, -1, np.int64)
    region[fg] = component
    linked = _link_across(region, z, int(component.max()) + 1, config.cluster_eps_m)
    labels[box][fg] = linked[component] + 1
    return labels


def _link_across(
    region: NDArray[np.int64], z: NDArray[np.float32], count: int, eps_m: float
) -> NDArray[np.int64]:
    """(count,) the group of each region of ``region`` (H, W; -1 none) two pixels apart.

    Looked for from the regions' border pixels only (those with an 8-neighbour of another
    region or none), at every offset of the 5x5 ring around them.
    """
    h, w = z.shape
    border = np.zeros((h, w), bool)
    for dr, dc in _HALF_NEIGHBOURS:
        a, b = _pair_slices(h, w, dr, dc)
        differ = region[a] != region[b]
        border[a] |= differ
        border[b] |= differ
    border &= region >= 0
    r, c = np.nonzero(border)
    own, z_own = region[r, c], z[r, c]
    src, dst = [], []
    for dr, dc in _RING2:
        rr, cc = r + dr, c + dc
        inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        rr, cc = np.where(inside, rr, 0), np.where(inside, cc, 0)
        other = region[rr, cc]
        joined = inside & (other >= 0) & (other != own) & (np.abs(z[rr, cc] - z_own) < eps_m)
        src.append(own[joined])
        dst.append(other[joined])
    return _components_of(src, dst, count)


def _connected(
    node: NDArray[np.int64], z: NDArray[np.float32], count: int, eps_m: float
) -> NDArray[np.int64]:
    """(count,) component of each node of ``node`` (H, W; -1 none) over the 8-neighbours.

    Two neighbouring pixels link their nodes when both have one and their depths ``z``
    (H, W) differ by less than ``eps_m``.
    """
    h, w = z.shape
    src, dst = [], []
    for dr, dc in _HALF_NEIGHBOURS:
        a, b = _pair_slices(h, w, dr, dc)
        na, nb = node[a], node[b]
        joined = (na >= 0) & (nb >= 0) & (np.abs(z[a] - z[b]) < eps_m)
        src.append(na[joined])
        dst.append(nb[joined])
    return _components_of(src, dst, count)


def _components_of(
    src: list[NDArray[np.int64]], dst: list[NDArray[np.int64]], count: int
) -> NDArray[np.int64]:
    """(count,) connected component of each of ``count`` nodes linked by the edge lists.

    ``src`` and ``dst``: arrays of the two ends of the edges, one pair of arrays per offset.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    i, j = np.concatenate(src), np.concatenate(dst)
    graph = coo_matrix((np.ones(i.size, np.int8), (i, j)), shape=(count, count))
    return connected_components(graph, directed=False)[1].astype(np.int64)  # type: ignore[no-any-return]


def _pair_slices(
    h: int, w: int, dr: int, dc: int
) -> tuple[tuple[slice, slice], tuple[slice, slice]]:
    """Slices ``a``, ``b`` of an (h, w) image with ``b`` the (dr, dc) neighbour of ``a``."""
    rows_a, rows_b = slice(0, h - dr), slice(dr, h)
    if dc >= 0:
        cols_a, cols_b = slice(0, w - dc), slice(dc, w)
    else:
        cols_a, cols_b = slice(-dc, w), slice(0, w + dc)
    return (rows_a, cols_a), (rows_b, cols_b)


def _merge(
    points: NDArray[np.float32], point_label: NDArray[np.int64], config: LocalizeConfig
) -> NDArray[np.int64]:
    """The DBSCAN localizer's fragment merging, on 1 cm voxels of the labelled points.

    Repeated while fragments join (at most ``_MERGE_ROUNDS`` times): a piece beyond the gap
    from an object but near a speck that joined it follows, as DBSCAN chains neighbourhoods.
    After the first round only the voxels that just joined an object and those of the
    fragments left are looked at: the others were too far already.
    """
    labelled = np.flatnonzero(point_label >= 0)
    if labelled.size == 0:
        return point_label
    voxels, inverse = voxelize(points[labelled], config.voxel_m)
    voxel_label = np.empty(len(voxels), np.int64)
    voxel_label[inverse] = point_label[labelled]  # a voxel holds one object's points
    use = np.ones(len(voxels), bool)
    for _ in range(_MERGE_ROUNDS):
        merged = merge_fragments(voxels[use], voxel_label[use], point_label, config)
        if np.array_equal(merged, point_label):
            break
        now = np.empty_like(voxel_label)
        now[inverse] = merged[labelled]
        size = np.bincount(merged[labelled])
        use = (now != voxel_label) | (size[now] < config.merge_max_points)
        point_label, voxel_label = merged, now
    return point_label
