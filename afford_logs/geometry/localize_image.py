"""Find the objects of a depth frame on its pixel grid (``Localizer.IMAGE``, the default).

A depth frame is an organised cloud: neighbouring pixels are neighbouring rays, so objects
are found by connected components on the image instead of a 3D neighbour search. The steps:

1. The structure planes (table, floor, walls) are fitted as by the DBSCAN localizer
   (:func:`~afford_logs.geometry.localize.structure_planes`: seeded RANSAC, least-squares
   refinement, the structure test) but on ``plane_voxel_m`` (2 cm) voxels of a pixel
   subgrid (every ``plane_stride``-th pixel of every ``plane_stride``-th row, about 8,000
   pixels whatever the resolution): a few thousand voxels describe a plane as well as all
   of them, at a tenth of the cost.
2. Every valid pixel off the planes' noise bands and on the camera's side of the support is
   foreground (each plane's noise measured on the same subgrid, the distances in float32).
3. Foreground pixels are joined to their 8 neighbours when their depths differ by less than
   ``cluster_eps_m`` (DBSCAN's distance: the 3D gap between neighbouring rays is about their
   depth step), and the objects are the connected components of that pixel graph
   (:mod:`afford_logs.geometry.components`, on the foreground pixels only): an object in
   front of another (or of a wall's leftovers) is cut from it by the depth step between them.
4. Fragment merging (on 1 cm voxels of the object pixels near the fragments, repeated so
   that pieces chain as DBSCAN's neighbourhoods do), the size / extent filters and the
   choice of support (its extent measured on the subgrid) are the
   DBSCAN localizer's; the result is the same
   :class:`~afford_logs.geometry.localize.Localization`.

Everything is numpy (and pykdtree's C KD-tree); no per-point Python.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from afford_logs.geometry.localize import (
    Localization,
    LocalizeConfig,
    PixelGrid,
    _signed_distance,
    cell_keys,
    mask_rows,
    merge_fragments,
    noise_coefficient,
    objects_from_labels,
    structure_planes,
    take_rows,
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
_MIN_SUBGRID_POINTS = 4096  # fewer: measure on every point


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
    z = np.ascontiguousarray(pts[:, 2])  # read by most steps: a strided column is slow
    keep = valid_mask(pts, cfg, z=z)
    if np.count_nonzero(keep) < cfg.min_points:
        return Localization(objects=())
    ascending = grid.ascending or _ascending(pixel)
    probe = _subgrid_rows(pixel, height, width, cfg.stride_for(height, width), ascending=ascending)
    probe = probe[keep[probe]]
    voxels, _ = voxelize(take_rows(pts, probe), cfg.plane_voxel_m)
    planes = structure_planes(voxels, cfg, shortlist=_PLANE_SHORTLIST)
    removed = [plane for plane, _ in planes]
    # the plane noise and the table's extent from the subgrid where it holds enough points
    # (a 640x480 frame's holds ~8,000); a small image's whole cloud is cheap anyway
    if len(probe) >= _MIN_SUBGRID_POINTS:
        measured, table = probe, probe
    else:
        measured, table = np.flatnonzero(keep), None
    fg_rows = _off_planes(pts, keep, planes, cfg, measured, z=z)
    if fg_rows.size < cfg.min_points:
        return with_support((), removed, pts, cfg, table_rows=table)

    # gathered once: the components, the merging and the filters read it
    fg = take_rows(pts, fg_rows)
    component = _components(pixel[fg_rows], z[fg_rows], (height, width), cfg, ascending=ascending)
    point_label = _merge(fg, component, cfg)
    objects = objects_from_labels(fg, fg_rows, point_label, cfg)
    return with_support(objects, removed, pts, cfg, table_rows=table)


def _subgrid_rows(
    pixel: NDArray[np.int64], height: int, width: int, stride: int, *, ascending: bool | None = None
) -> NDArray[np.int64]:
    """Rows (sorted) of the points on every ``stride``-th pixel of every ``stride``-th row.

    ``pixel`` (N,) the points' flat pixels; deproject gives them sorted, then this is a binary
    search of the subgrid's few thousand pixels instead of a pass over the image.
    ``ascending``: whether ``pixel`` is known to be sorted (None: checked here).
    """
    wanted = (np.arange(0, height, stride)[:, None] * width + np.arange(0, width, stride)).reshape(
        -1
    )
    if not (_ascending(pixel) if ascending is None else ascending):
        row_of_pixel = np.full(height * width, -1, np.int64)
        row_of_pixel[pixel] = np.arange(len(pixel))
        rows = row_of_pixel[wanted]
        return np.sort(rows[rows >= 0])
    at = np.minimum(np.searchsorted(pixel, wanted), max(len(pixel) - 1, 0))
    return at[pixel[at] == wanted] if len(pixel) else np.zeros(0, np.int64)


def _off_planes(
    pts: NDArray[np.float32],
    keep: NDArray[np.bool_],
    planes: list[tuple[NDArray[np.float64], bool]],
    cfg: LocalizeConfig,
    probe: NDArray[np.int64],
    *,
    z: NDArray[np.float32] | None = None,
) -> NDArray[np.int64]:
    """Rows of ``keep`` that no structure plane removes (the foreground), sorted. ``z``:
    ``pts[:, 2]`` as a contiguous array.

    :func:`~afford_logs.geometry.localize.off_structure` with each plane's noise coefficient
    measured on the ``probe`` subgrid (a median of thousands of points, not of hundreds of
    thousands; on all the points where too few of the subgrid's are near it) and the
    distances in float32.
    """
    keep = keep.copy()
    z = np.ascontiguousarray(pts[:, 2]) if z is None else z
    z2 = z * z
    p_probe = take_rows(pts, probe).astype(np.float64)
    z2_probe = p_probe[:, 2] ** 2
    for plane, support in planes:
        k = noise_coefficient(z2_probe, p_probe @ plane[:3] + plane[3], cfg)
        if k is None:  # too little of this plane on the subgrid: measured on all points
            rows = np.flatnonzero(keep)
            k = noise_coefficient(
                z2[rows].astype(np.float64), _signed_distance(take_rows(pts, rows), plane), cfg
            )
        if k is None:
            k = cfg.plane_noise_per_m2
        dist = pts @ plane[:3].astype(np.float32)  # (N, 3) @ (3,): one pass, no column copies
        dist += np.float32(plane[3])
        band = np.float32(cfg.plane_band_sigmas * k) * z2
        np.maximum(band, np.float32(cfg.plane_min_band_m), out=band)
        keep &= dist > band if support else np.abs(dist) > band
    return np.flatnonzero(keep)


def _components(
    pix: NDArray[np.int64],
    z: NDArray[np.float32],
    shape: tuple[int, int],
    config: LocalizeConfig,
    *,
    ascending: bool | None = None,
) -> NDArray[np.int64]:
    """(K,) the region of each foreground pixel ``pix`` (K,) of depth ``z`` (K,); -1 is none.

    Two 8-neighbours are joined when their depths differ by less than ``cluster_eps_m``; the
    regions are the connected components of that pixel graph (union-find rounds in numpy,
    :mod:`afford_logs.geometry.components`). Regions that come within two pixels of each other
    at such a depth difference are joined too: DBSCAN's neighbourhood reaches past a missing
    pixel or a one-pixel step, so does this (looked for from the regions' border pixels only:
    those with an 8-neighbour of another region or of none). All the work is on the K
    foreground pixels, through an image of their nodes over the box around them (padded by 2:
    -1 no node, -2 outside the box); regions are numbered in raster order of their first
    pixel. ``ascending``: whether ``pix`` is known to be sorted (None: checked here).
    """
    count = len(pix)
    if count == 0:
        return np.zeros(0, np.int64)
    width = shape[1]
    # raster order (infer's pixels come so: deproject gives them sorted)
    known = _ascending(pix) if ascending is None else ascending
    order = None if known else np.argsort(pix, kind="stable")
    pix_s, z_s = (pix, z) if order is None else (pix[order], z[order])
    r, c = np.divmod(pix_s, width)
    r0, c0 = int(r.min()), int(c.min())
    bh, bw = int(r.max()) - r0 + 1, int(c.max()) - c0 + 1
    pw = bw + 4
    node_img = np.full((bh + 4) * pw, -2, np.int32)
    node_img.reshape(bh + 4, pw)[2:-2, 2:-2] = -1
    at = (r - r0 + 2) * pw + (c - c0 + 2)
    node_img[at] = np.arange(count, dtype=np.int32)
    eps = np.float32(config.cluster_eps_m)

    component = _pixel_components(node_img, at, z_s, pw, eps)
    # the region of every box pixel (-1 no node, -2 outside the box), and its depth: each
    # neighbour below is then one gather, not a node gather and a gather through it
    comp = component.astype(np.int32)
    comp_img = node_img  # not read as nodes again: reused
    comp_img[at] = comp
    border = np.zeros(count, bool)
    for dr, dc in _HALF_NEIGHBOURS:
        for off in (dr * pw + dc, -(dr * pw + dc)):
            nb = comp_img[at + off]
            border |= (nb != comp) & (nb != -2)  # another region, or no node (not outside)
    rim = np.flatnonzero(border)
    own, at_rim = comp[rim], at[rim]
    z_img = np.zeros(len(comp_img), np.float32)
    z_img[at] = z_s
    z_own = z_img[at_rim]
    src, dst = [], []
    for dr, dc in _RING2:
        ring = at_rim + (dr * pw + dc)
        other = comp_img[ring]
        joined = (other >= 0) & (other != own) & (np.abs(z_img[ring] - z_own) < eps)
        src.append(own[joined].astype(np.int64))
        dst.append(other[joined].astype(np.int64))
    linked = _components_of(src, dst, int(component.max()) + 1)[component]
    if order is None:
        return linked
    out = np.empty(count, np.int64)
    out[order] = linked
    return out


def _ascending(a: NDArray[np.int64]) -> bool:
    """``a`` (N,) is strictly increasing (one pass; true for fewer than two values)."""
    return len(a) < 2 or bool(np.all(a[1:] > a[:-1]))


def _pixel_components(
    node_img: NDArray[np.int32],
    at: NDArray[np.int64],
    z: NDArray[np.float32],
    pw: int,
    eps: np.float32,
) -> NDArray[np.int64]:
    """(K,) connected component of each of K nodes (raster order, at ``at`` in the padded
    node image ``node_img`` of row pitch ``pw``) over their joined 8-neighbours.

    The graph is made small first: pixels joined to their right neighbour form runs along
    the rows, and of the joins to the row below only those that link a pair of runs the join
    just left of them did not are kept (a handful per pair of touching runs instead of one
    per pixel). Components are numbered in raster order of their first pixel.
    """
    count = len(at)
    right = node_img[at + 1]  # the right neighbour's node is the next one, if any
    step = np.zeros(count, z.dtype)  # |z[i] - z[i + 1]|, 0 for the last node
    np.subtract(z[:-1], z[1:], out=step[:-1])
    joined_right = (right >= 0) & (np.abs(step, out=step) < eps)
    starts = np.ones(count, bool)
    starts[1:] = ~joined_right[:-1]
    run = np.cumsum(starts) - 1
    left_same_run = ~starts  # node i-1 is i's left neighbour, in the same run
    src, dst = [], []
    for dc in (-1, 0, 1):
        below = node_img[at + (pw + dc)]
        joined = (below >= 0) & (np.abs(z - z[below]) < eps)
        their_run = np.where(joined, run[below], -1)
        # the same pair of runs as the join from the pixel to the left: nothing new
        repeat = np.zeros(count, bool)
        repeat[1:] = left_same_run[1:] & joined[:-1] & (their_run[:-1] == their_run[1:])
        keep = joined & ~repeat
        src.append(run[keep])
        dst.append(their_run[keep])
    return _components_of(src, dst, int(run[-1]) + 1)[run]


def _components_of(
    src: list[NDArray[np.int64]], dst: list[NDArray[np.int64]], count: int
) -> NDArray[np.int64]:
    """(count,) connected component of each of ``count`` nodes linked by the edge lists.

    ``src`` and ``dst``: arrays of the two ends of the edges, one pair of arrays per offset.
    """
    from afford_logs.geometry.components import connected_labels

    return connected_labels(np.concatenate(src), np.concatenate(dst), count)


def _merge(
    points: NDArray[np.float32], point_label: NDArray[np.int64], config: LocalizeConfig
) -> NDArray[np.int64]:
    """The DBSCAN localizer's fragment merging, on 1 cm voxels of the labelled points.

    Repeated while fragments join (at most ``_MERGE_ROUNDS`` times): a piece beyond the gap
    from an object but near a speck that joined it follows, as DBSCAN chains neighbourhoods.
    After the first round only the voxels that just joined an object and those of the
    fragments left are looked at: the others were too far already. Only the voxels within
    reach of a fragment are made at all (the whole voxels of the coarse cells, ``merge_gap_m``
    + a voxel wide, around the fragments' points): a voxel farther from every fragment can be
    no fragment's nearest within the gap, so the result is the same.
    """
    labelled = np.flatnonzero(point_label >= 0)
    if labelled.size == 0:
        return point_label
    size = np.bincount(point_label[labelled])
    small = (size > 0) & (size < config.merge_max_points)
    if not small.any() or not (size >= config.merge_max_points).any():
        return point_label
    near = _near_fragments(take_rows(points, labelled), small[point_label[labelled]], config)
    labelled = labelled[near]
    if not (size[point_label[labelled]] >= config.merge_max_points).any():
        return point_label  # no object within reach of any fragment: nothing can join
    voxels, inverse = voxelize(take_rows(points, labelled), config.voxel_m)
    voxel_label = np.empty(len(voxels), np.int64)
    voxel_label[inverse] = point_label[labelled]  # a voxel holds one object's points
    use = np.ones(len(voxels), bool)
    for _ in range(_MERGE_ROUNDS):
        merged = merge_fragments(mask_rows(voxels, use), voxel_label[use], point_label, config)
        if np.array_equal(merged, point_label):
            break
        now = np.empty_like(voxel_label)
        now[inverse] = merged[labelled]
        size = np.bincount(merged[labelled])
        use = (now != voxel_label) | (size[now] < config.merge_max_points)
        point_label, voxel_label = merged, now
    return point_label


def _near_fragments(
    points: NDArray[np.float32], fragment: NDArray[np.bool_], config: LocalizeConfig
) -> NDArray[np.bool_]:
    """(N,) True for the points of ``points`` (N, 3) in a coarse cell next to a ``fragment``
    point's (or its own): cells of whole voxels, ``merge_gap_m`` + one voxel wide."""
    reach = int(np.ceil(config.merge_gap_m / config.voxel_m)) + 1  # voxels per coarse cell
    flat, dims = cell_keys(points, config.voxel_m, group=reach, pad=1)
    around = np.array(
        [
            (a * dims[1] + b) * dims[2] + c
            for a in (-1, 0, 1)
            for b in (-1, 0, 1)
            for c in (-1, 0, 1)
        ]
    )
    marked = np.zeros(int(dims.prod()), bool)
    marked[(np.unique(flat[fragment])[:, None] + around).reshape(-1)] = True
    return marked[flat]  # type: ignore[no-any-return]
