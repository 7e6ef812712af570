"""Choose the plane the objects stand on (the support), and keep the objects that stand on it.

Both localizers (``dbscan`` in :mod:`afford_logs.geometry.localize`, ``image`` in
:mod:`afford_logs.geometry.localize_image`) end here: they hand over the objects they found
and the structure planes they removed, and get back the
:class:`~afford_logs.geometry.localize.Localization`.

The support is chosen among the structure planes found (table, floor, walls), not simply the
largest: its normal must be within ``support_cone_deg`` of the camera's up (-y), the objects
must stand above it, and of several such planes the one closest under the objects wins (a
table top over the floor). A wall (normal near horizontal, 90 degrees or more from -y for a
camera that looks level or down) never is the support, even when it is the biggest plane, as
in a room corner. Once the support is known, a cluster floating over a smaller one just under
it gets that one as its foot, and an object must stand on the support's largest patch.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from afford_logs.geometry.localize import (
    Localization,
    LocalizeConfig,
    _signed_distance,
    column_max,
    column_min,
    in_support_cone,
    largest_patch,
    mask_rows,
    median_of,
    plane_coords,
    quantiles_of,
    take_rows,
)


def with_support(
    objects: tuple[NDArray[np.int64], ...],
    planes: list[NDArray[np.float64]],
    points: NDArray[np.float32],
    config: LocalizeConfig,
    *,
    table_rows: NDArray[np.int64] | None = None,
) -> Localization:
    """Pick the support of ``objects`` (rows of ``points``) among the structure ``planes``.

    ``table_rows``: the rows of ``points`` the support's extent is measured on (the image
    localizer's pixel subgrid); by default every k-th row, 50,000 at most.

    Candidates: normal within the cone of the camera's -y (see the module docstring).
    With objects, a candidate must have ``support_above_fraction`` of some object's points
    above it; the one with the most such objects wins, then the one closest under them (the
    median height of their points). Without objects, the largest candidate is the support.
    """
    candidates = [p for p in planes if in_support_cone(p, config)]
    if not candidates:
        return Localization(objects=objects)
    best = candidates[0]  # fitted first: the largest
    clouds = [take_rows(points, o) for o in objects]
    if objects:
        above_of = []
        for plane in candidates:
            heights = [_signed_distance(c, plane) for c in clouds]
            above_of.append([h for h in heights if (h > 0).mean() >= config.support_above_fraction])
        most = max(len(above) for above in above_of)
        if most == 0:
            return Localization(objects=objects)
        # the most objects above wins; of several, the closest under them (the mean of their
        # median heights: medians only for a tie), then the one fitted first
        tied = [k for k, above in enumerate(above_of) if len(above) == most]
        if len(tied) > 1:
            tied.sort(key=lambda k: (float(np.mean([median_of(h) for h in above_of[k]])), k))
        best = candidates[tied[0]]
    norm = float(np.linalg.norm(best[:3]))
    normal, offset = best[:3] / norm, float(best[3]) / norm
    if objects:
        objects = _standing_objects(objects, clouds, points, normal, offset, config, table_rows)
    return Localization(objects=objects, support_normal=normal, support_offset=offset)


class _DistanceMap:
    """Distances (m) to the nearest of some points (M, 2), on a grid of ``cell_m`` cells.

    The grid spans the points and ``also`` (the point sets that will be asked about), with
    a margin; a query point's distance is that of its cell's centre to the nearest occupied
    cell's centre: exact Euclidean (``ndimage.distance_transform_edt`` of the grid's empty
    cells gives the same), read from pykdtree's KD-tree over the occupied cells, which spares
    infer scipy's image module.
    """

    def __init__(
        self, xy: NDArray[np.float64], also: list[NDArray[np.float64]], cell_m: float
    ) -> None:
        from afford_logs.geometry.kdtree import kd_tree

        every = [xy] + [a for a in also if len(a)]
        self.low = np.min([column_min(a) for a in every], axis=0) - cell_m
        high = np.max([column_max(a) for a in every], axis=0) + cell_m
        self.cell_m = cell_m
        self.shape = np.floor((high - self.low) / cell_m).astype(np.int64) + 1
        cell = self._cells(xy)
        mark = np.zeros(int(self.shape.prod()), bool)
        mark[cell[:, 0] * self.shape[1] + cell[:, 1]] = True
        occupied = np.divmod(np.flatnonzero(mark), self.shape[1])  # each occupied cell once
        self.tree = kd_tree(np.stack(occupied, axis=1).astype(np.float64))

    def _cells(self, xy: NDArray[np.float64]) -> NDArray[np.int64]:
        cell = np.floor((xy - self.low) / self.cell_m).astype(np.int64)
        return np.clip(cell, 0, self.shape - 1)  # type: ignore[no-any-return]

    def distance(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N,) the distance of each of ``xy`` (N, 2) to the nearest point."""
        cell = self._cells(xy)
        # points share cells (a few per cell here): each distinct cell is looked up once
        key, inverse = np.unique(cell[:, 0] * self.shape[1] + cell[:, 1], return_inverse=True)
        at = np.stack(np.divmod(key, self.shape[1]), axis=1).astype(np.float64)
        dist, _ = self.tree.query(at, k=1)
        return np.asarray(dist, np.float64)[inverse.reshape(-1)] * self.cell_m


def _standing_objects(
    objects: tuple[NDArray[np.int64], ...],
    clouds: list[NDArray[np.float32]],
    points: NDArray[np.float32],
    normal: NDArray[np.float64],
    offset: float,
    config: LocalizeConfig,
    table_rows: NDArray[np.int64] | None = None,
) -> tuple[NDArray[np.int64], ...]:
    """Join each object's foot to it, then keep the objects that stand on the support.

    Distances to the support's largest patch are read from a distance map of it on a 2 cm
    grid (within 1.4 cm of the points' own; the reach is 10 cm) instead of a nearest-point
    search over every point on the table.
    """
    from afford_logs.geometry.kdtree import kd_tree

    plane = np.r_[normal, offset]
    flat = [plane_coords(cloud, plane) for cloud in clouds]  # the objects' points
    cuts = [quantiles_of(h, (0.02, 0.1)) for _, h in flat]
    lows = [mask_rows(xy, h <= cut[1]) for (xy, h), cut in zip(flat, cuts, strict=True)]
    owner = np.arange(len(objects))
    tops = [float(h.max()) for _, h in flat]
    bottoms = [float(cut[0]) for cut in cuts]
    for j in range(len(objects) - 1, 0, -1):  # largest first: j is smaller than every i < j
        for i in range(j):
            top_j, low_i = tops[j], bottoms[i]
            # i floats (its lowest points well above the table) and j is under it
            if low_i < config.stack_lift_m or top_j > low_i + config.stack_gap_m / 4:
                continue
            gap = kd_tree(lows[i]).query(flat[j][0], k=1)[0].min()
            if gap <= config.stack_gap_m:
                owner[j] = owner[i]
                break
    pts = np.asarray(points, np.float32)
    table = pts[:: max(1, len(pts) // 50_000)] if table_rows is None else take_rows(pts, table_rows)
    support_xy, height = plane_coords(table, plane)
    on_plane = mask_rows(support_xy, np.abs(height) <= config.plane_dist_m)
    on_plane = mask_rows(on_plane, largest_patch(on_plane, 0.03))
    reach = _DistanceMap(on_plane, [xy for xy, _ in flat], 0.02) if len(on_plane) else None
    kept = []
    for i in np.flatnonzero(owner == np.arange(len(objects))):
        members = np.flatnonzero(owner == i)
        rows = (
            objects[i]
            if len(members) == 1
            else np.sort(np.concatenate([objects[k] for k in members]))
        )
        if reach is not None:
            if len(members) == 1:
                base = lows[i]
            else:  # an object with its foot: the lowest tenth of the two together
                xy = np.concatenate([flat[k][0] for k in members])
                h = np.concatenate([flat[k][1] for k in members])
                base = mask_rows(xy, h <= quantiles_of(h, (0.1,))[0])
            if median_of(reach.distance(base)) > config.support_reach_m:
                continue
        kept.append(rows)
    kept.sort(key=len, reverse=True)
    return tuple(kept)
