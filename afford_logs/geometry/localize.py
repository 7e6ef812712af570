"""Find the objects in one depth frame's point cloud, and keep their ids stable over frames.

Per frame: depth range and optional crop box, voxel downsampling, removal of the dominant
support plane (RANSAC) together with everything on its far side from the camera, clustering
of what is left, and filters on cluster size and extent. Two clusterings (:class:`Localizer`,
``--localizer``): ``image`` (the default, :mod:`afford_logs.geometry.localize_image`) finds
objects as connected regions of the depth image, with the planes fitted on a pixel subgrid;
``dbscan`` runs Euclidean clustering (DBSCAN) on the voxels and works on any cloud. There,
cluster labels are computed on the voxels and mapped back to every input point through the
voxel index of the point, so the full-resolution object points come out without any
per-point loop.

Points are in the camera optical frame (x right, y down, z forward), metres; the camera sits at
the origin, which is how "the far side of the plane" is decided.

:func:`localize` returns a :class:`Localization`: the objects and the plane they stand on
(the support), which :mod:`afford_logs.geometry.frame` turns into the object frame's "up".
The support is chosen among the structure planes found here (table, floor, walls), not simply
the largest, by :mod:`afford_logs.geometry.support`, which both localizers end with.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import NDArray

_PRESCREEN = 512  # voxels every RANSAC candidate is scored on first, with a shortlist
_GATHER_BY_PASS = 8  # objects_from_labels: up to this many groups, one pass over the labels each


class Localizer(Enum):
    """How the objects are found once the structure planes are off (``--localizer``)."""

    IMAGE = "image"  # connected components on the depth image's pixel grid (the default)
    DBSCAN = "dbscan"  # DBSCAN on 1 cm voxels: any cloud, no pixel grid needed; slower


@dataclass(frozen=True, eq=False)
class PixelGrid:
    """Where the points of a cloud are on their depth image: what the image localizer needs.

    ``index`` (N,) int64: the flat row-major pixel of each point (``deproject``'s
    ``pixel_index``); ``shape``: the image's (height, width). ``ascending``: ``index`` is
    known to be strictly increasing (deproject's order), so the localizer does not check it
    (a pass over every point); a wrong True gives wrong objects.
    """

    index: NDArray[np.int64]
    shape: tuple[int, int]
    ascending: bool = False


@dataclass(frozen=True)
class LocalizeConfig:
    """Parameters of :func:`localize_objects`; the defaults suit a D435 at 0.3-2.5 m.

    ``min_points`` counts full-resolution points of a cluster, ``cluster_min_voxels`` is the
    DBSCAN core-point neighbour count on the voxel grid. ``min_extent_m`` / ``max_extent_m``
    bound the largest side of a cluster's axis-aligned box: specks and walls are dropped.
    ``crop_box`` is ``((xmin, ymin, zmin), (xmax, ymax, zmax))`` in the camera frame.
    A cluster of fewer than ``merge_max_points`` points within ``merge_gap_m`` of a cluster at
    least 1 / ``merge_ratio`` times its size is a piece of that object (cut off by the stereo
    shadow or a self-occlusion) and joins it.
    A plane is removed only when it holds at least ``min_plane_fraction`` of the voxels, and up
    to ``max_planes`` planes are removed (a room corner has a floor and two walls); everything
    within the plane's noise band (``plane_band_sigmas`` times the depth noise measured on the
    plane, sigma = k z**2, at least ``plane_min_band_m``; k = ``plane_noise_per_m2`` when the
    plane has too few points to measure) or beyond it goes. A plane after the first must be
    structure too: covering ``min_structure_area_m2`` or with a connected patch wider than
    ``min_structure_extent_m`` (an object's flat face is neither; a small table its objects
    cut into pieces still covers the area).
    ``cluster_min_voxels`` well above the count of a line of voxels keeps the streaks of
    "flying pixels" between a foreground edge and the wall behind it from bridging clusters.
    A structure plane is a candidate support when its normal is within ``support_cone_deg``
    of the camera's -y (generous: a camera looking down 70 degrees sees the table's normal 70
    degrees from its -y; a wall seen by a level camera is at 90) and at least
    ``support_above_fraction`` of an object's points lie above it.
    ``localizer`` picks the clustering (:class:`Localizer`). The image localizer fits the
    planes on ``plane_voxel_m`` voxels of every ``plane_stride``-th pixel of every
    ``plane_stride``-th row (by default the largest stride whose subgrid still holds
    ``plane_probe_pixels`` pixels of the image: 6 at 640x480, 3 at 320x240, 10 at 1280x720,
    so the plane fit costs the same at any resolution) and joins neighbouring pixels whose
    depths differ by less than ``cluster_eps_m``: the 3D gap between neighbouring rays is
    about their depth step, so this is DBSCAN's distance on the pixel grid.
    A plane parallel to the support found after it is a higher support (a table top over the
    floor) only when less than ``slice_ratio`` times its inliers lie within ``slice_depth_m``
    under it: seen from above, little is visible just under a table top, while a plane through
    the tops of objects (a laptop's lid and a display's edge at one height) has their bodies
    there; such a plane ends the search for structure, as does one within ``slice_depth_m``
    of a support-like plane found before it (what is left of the table's noise band with
    the objects' feet, a few degrees off the table: a table top stands far higher over a
    floor).
    Once the support is known, an object must stand on it: the lowest tenth of its points
    within ``support_reach_m`` (along the plane) of visible support points, which drops
    pieces of the room beyond the table's edge (a wall cut by the image border). A larger
    cluster whose lowest points are ``stack_lift_m`` or more above the support does not stand
    by itself: a smaller cluster wholly under it and within ``stack_gap_m`` of its lowest
    points along the plane is its foot (a display's stand, cut from the screen by its thin
    neck) and joins it.
    """

    localizer: Localizer = Localizer.IMAGE
    plane_stride: int | None = None
    plane_probe_pixels: int = 8000
    plane_voxel_m: float = 0.02

    voxel_m: float = 0.01
    plane_dist_m: float = 0.015
    plane_min_band_m: float = 0.004
    plane_band_sigmas: float = 3.5
    plane_noise_per_m2: float = 0.01
    plane_iterations: int = 300
    min_plane_fraction: float = 0.15
    max_planes: int = 5
    min_structure_extent_m: float = 0.8
    min_structure_area_m2: float = 0.35
    cluster_eps_m: float = 0.045
    cluster_min_voxels: int = 12
    min_points: int = 200
    min_extent_m: float = 0.03
    max_extent_m: float = 1.2
    depth_range_m: tuple[float, float] = (0.2, 3.0)
    crop_box: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    max_objects: int = 32
    merge_gap_m: float = 0.06
    merge_max_points: int = 800
    merge_ratio: float = 0.2
    support_cone_deg: float = 75.0
    support_above_fraction: float = 0.9
    slice_depth_m: float = 0.10
    slice_ratio: float = 0.3
    support_reach_m: float = 0.10
    stack_gap_m: float = 0.08
    stack_lift_m: float = 0.06
    seed: int = 0

    def stride_for(self, height: int, width: int) -> int:
        """The image localizer's plane subgrid stride for an image of ``height`` x ``width``."""
        if self.plane_stride is not None:
            return max(1, int(self.plane_stride))
        return max(1, int(np.sqrt(height * width / max(1, self.plane_probe_pixels))))


@dataclass(frozen=True, eq=False)
class Localization:
    """What :func:`localize` found in one cloud: the objects and the plane they stand on.

    ``objects``: the row indices (K_i,) int64 into the input points of each object, largest
    first. ``support_normal`` (3,) float64: unit normal of the support plane in the camera
    optical frame, pointing away from the table towards the side the camera (and the objects)
    are on, i.e. "up"; ``support_offset`` its offset d (metres), the plane being
    ``support_normal @ p + d = 0`` with d > 0 (the camera is above it). Both None when no
    plane qualifies as a support (see :mod:`afford_logs.geometry.support`): the caller then
    takes "up" from elsewhere (an accelerometer, the camera's -y).

    Another localizer (the depth-image one) returns the same type; this is the whole contract.
    """

    objects: tuple[NDArray[np.int64], ...]
    support_normal: NDArray[np.float64] | None = None
    support_offset: float | None = None

    @property
    def has_support(self) -> bool:
        """A support plane was found."""
        return self.support_normal is not None


def column_min(a: NDArray) -> NDArray:
    """(C,) the minimum of each column of ``a`` (N, C): column by column, which numpy does
    several times faster than ``a.min(axis=0)`` for a few columns."""
    return np.array([a[:, k].min() for k in range(a.shape[1])], a.dtype)


def column_max(a: NDArray) -> NDArray:
    """(C,) the maximum of each column of ``a`` (N, C) (see :func:`column_min`)."""
    return np.array([a[:, k].max() for k in range(a.shape[1])], a.dtype)


def column_mean(a: NDArray) -> NDArray:
    """(C,) the mean of each column of ``a`` (N, C), column by column: 5x faster than
    ``a.mean(axis=0)``, whose sum over the rows also rounds more (pairwise per column here)."""
    return np.array([a[:, k].mean() for k in range(a.shape[1])], a.dtype)


def median_of(values: NDArray[np.float64]) -> float:
    """``np.median`` of a 1-D float array without NaN: one partition and np.median's own rule
    (the middle value, or the mean of the two middle ones), without its checks and copies:
    2-3x faster on an object's 10,000 heights. NaN for an empty array."""
    n = len(values)
    if n == 0:
        return float("nan")
    half = n // 2
    if n % 2:
        return float(np.partition(values, half)[half])
    part = np.partition(values, (half - 1, half))
    return float((part[half - 1] + part[half]) / 2)


def quantiles_of(values: NDArray[np.float64], qs: tuple[float, ...]) -> list[float]:
    """``np.quantile(values, qs)`` (its default linear rule, the same floating-point steps) of
    a non-empty 1-D float array without NaN, by one partition: 3x faster on 10,000 values."""
    n = len(values)
    q = np.asarray(qs, np.float64)
    virtual = (n - 1) * q  # numpy's virtual index for its linear rule
    before = np.floor(virtual)
    after = before + 1
    high, low = virtual >= n - 1, virtual < 0
    before[high], after[high] = -1, -1
    before[low], after[low] = 0, 0
    below, above = before.astype(np.intp), after.astype(np.intp)
    part = np.partition(values, np.unique(np.concatenate(([0, n - 1], below % n, above % n))))
    a, b = part[below], part[above]
    t = virtual - below
    diff = b - a
    out = a + diff * t
    np.subtract(b, diff * (1 - t), out=out, where=t >= 0.5)  # numpy's _lerp
    return [float(v) for v in out]


def take_rows(a: NDArray, index: NDArray) -> NDArray:
    """``a[index]`` for an (N, C) ``a`` and integer ``index``: ``np.take`` along the rows, 4x
    faster than advanced indexing for the few columns of a cloud (the same values)."""
    return np.take(a, index, axis=0)


def mask_rows(a: NDArray, mask: NDArray[np.bool_]) -> NDArray:
    """``a[mask]`` for an (N, C) ``a`` and a boolean ``mask`` (N,): the rows by their
    positions, 2-8x faster than a boolean index over the rows (the same values)."""
    return np.take(a, np.flatnonzero(mask), axis=0)


def cell_keys(
    points: NDArray[np.floating], cell_m: float, *, group: int = 1, pad: int = 0
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """One int key per row of ``points`` (N, 3): its cell of edge ``cell_m`` (``floor(p /
    cell_m)`` in the points' dtype), or of ``group`` such cells a side (``// group`` of that),
    row-major over the box of the cells with ``pad`` free cells on each side (so neighbours
    of every cell have keys too); and the grid's dims (3,).

    Column by column on contiguous floats: the same keys from the int64 (N, 3) cells took 9x
    longer (strided int64 columns, numpy's slow integer floor division).
    """
    cols = []
    for k in range(3):
        c = np.floor(np.ascontiguousarray(points[:, k]) / cell_m)
        if group > 1:  # exact: integers well under 2**53 divided in float64, then floored
            c = np.floor(c.astype(np.float64) / group)
        cols.append(c)
    if len(points) == 0:
        return np.zeros(0, np.int64), np.full(3, 1 + 2 * pad, np.int64)
    low = [float(c.min()) - pad for c in cols]
    dims = np.array([int(float(c.max()) - lo) + 1 + pad for c, lo in zip(cols, low, strict=True)])
    flat = (cols[0] - low[0]).astype(np.int64)
    for c, lo, d in zip(cols[1:], low[1:], dims[1:], strict=True):
        flat *= d
        flat += (c - lo).astype(np.int64)
    return flat, dims


def voxelize(
    points: NDArray[np.float32], voxel_m: float
) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """Return voxel centroids (M, 3) and, for every point, the row of its voxel (N,)."""
    flat, _ = cell_keys(points, voxel_m)
    inverse, counts = _group_keys(flat)
    sums = np.stack(
        [np.bincount(inverse, weights=points[:, k], minlength=counts.size) for k in range(3)],
        axis=1,
    )
    return (sums / counts[:, None]).astype(np.float32), inverse


def _group_keys(flat: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """``np.unique(flat, return_inverse=True, return_counts=True)``'s inverse and counts for
    non-negative keys (N,): one sort of key * N + row instead of an argsort, 1.3-1.5x faster,
    the same groups in the same (ascending key) order."""
    n = len(flat)
    if n == 0 or int(flat.max()) >= np.iinfo(np.int64).max // max(n, 1):
        _, inverse, counts = np.unique(flat, return_inverse=True, return_counts=True)
        return inverse.reshape(-1).astype(np.int64), counts
    combined = flat * n + np.arange(n, dtype=np.int64)
    combined.sort()
    keys, rows = np.divmod(combined, n)
    start = np.empty(n, bool)
    start[0] = True
    np.not_equal(keys[1:], keys[:-1], out=start[1:])
    inverse = np.empty(n, np.int64)
    inverse[rows] = np.cumsum(start) - 1
    return inverse, np.diff(np.append(np.flatnonzero(start), n))


def _fit_plane(
    voxels: NDArray[np.float32],
    config: LocalizeConfig,
    *,
    removed: list[NDArray[np.float64]],
    shortlist: int | None = None,
) -> NDArray[np.float64] | None:
    """RANSAC plane (a, b, c, d), normal towards the camera, or None when it is no structure.

    A plane is structure (table, floor, wall) when it holds ``min_plane_fraction`` of the
    voxels and, after the first one, when it covers ``min_structure_area_m2`` or its largest
    connected patch spans more than ``min_structure_extent_m`` (:func:`_is_structure`): a
    flat face of an object is not removed, nor a plane that merely cuts through several
    objects. The RANSAC model is refined by least squares on its
    inliers.
    """
    if len(voxels) < 3:
        return None
    inliers = _ransac_plane(voxels, config, shortlist=shortlist)
    if len(inliers) < config.min_plane_fraction * len(voxels):
        return None
    on_plane = take_rows(voxels, np.asarray(inliers, np.int64)).astype(np.float64)
    # RANSAC's 3-point model can be tilted by a fraction of a degree (a centimetre over a
    # table): refit by least squares, re-select inliers, a few rounds.
    last = None
    for _ in range(3):
        centre = column_mean(on_plane)
        offsets = on_plane - centre
        normal = np.linalg.eigh(offsets.T @ offsets)[1][:, 0]  # least variance: the normal
        plane = np.r_[normal, -normal @ centre]
        near = np.abs(_signed_distance(voxels, plane)) < config.plane_dist_m / 2
        if near.sum() < 3:
            break
        if last is not None and np.array_equal(near, last):
            break  # the same inliers again: every further round fits this same plane
        last = near
        on_plane = mask_rows(voxels, near).astype(np.float64)
    if plane[3] < 0:  # signed distance of the camera (origin) is d: make it positive
        plane = -plane
    if removed and not _is_structure(on_plane, plane, config):
        return None
    return plane  # type: ignore[no-any-return]


def _ransac_plane(
    voxels: NDArray[np.float32], config: LocalizeConfig, *, shortlist: int | None = None
) -> NDArray[np.int64]:
    """Return the inlier rows of the best RANSAC plane (vectorised numpy, seeded: repeatable).

    open3d's segment_plane runs its iterations on several threads and, seeded or not, does not
    give the same plane twice on near-ties; here all candidate planes are scored at once
    against a fixed subsample of the voxels. ``shortlist`` N: score every candidate on 512
    voxels first and only the N best of them on the whole subsample (about 4x less work; the
    best plane is near the top of any fair sample).
    """
    rng = np.random.default_rng(config.seed)
    pts = voxels.astype(np.float64)
    n = len(pts)
    # Scoring on a few thousand voxels ranks the candidates as well as scoring on all of them.
    probe = pts if n <= 4096 else take_rows(pts, rng.choice(n, 4096, replace=False))
    tri = take_rows(pts, rng.integers(0, n, size=(config.plane_iterations, 3)))  # (I, 3, 3)
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # (I, 3)
    length = np.linalg.norm(normals, axis=1)
    ok = length > 1e-12
    normals = normals[ok] / length[ok, None]
    offsets = -(normals * tri[ok, 0]).sum(axis=1)  # (I,)
    if len(normals) == 0:
        return np.zeros(0, np.int64)
    nf, of = normals.astype(np.float32), offsets.astype(np.float32)
    if shortlist is not None and len(nf) > shortlist and len(probe) > _PRESCREEN:
        pre = take_rows(probe, rng.choice(len(probe), _PRESCREEN, replace=False))
        first = _inlier_counts(pre, nf, of, config.plane_dist_m)
        top = np.argsort(-first, kind="stable")[:shortlist]
        counts = np.zeros(len(nf), np.int64)
        counts[top] = _inlier_counts(probe, nf[top], of[top], config.plane_dist_m)
    else:
        counts = _inlier_counts(probe, nf, of, config.plane_dist_m)
    best = int(np.argmax(counts))
    plane = np.r_[normals[best], offsets[best]]
    return np.flatnonzero(np.abs(_signed_distance(voxels, plane)) < config.plane_dist_m)


def _inlier_counts(
    probe: NDArray[np.float64],
    normals: NDArray[np.float32],
    offsets: NDArray[np.float32],
    dist_m: float,
) -> NDArray[np.int64]:
    """(I,) how many of ``probe`` (P, 3) lie within ``dist_m`` of each plane (I, 3) + (I,)."""
    # one float32 (I, 3) @ (3, P) product, then in place (the temporaries cost more than it);
    # a plane per row: the counts are contiguous row reductions (axis 0 was 10-30% slower)
    dist = normals @ probe.astype(np.float32).T
    dist += offsets[:, None]
    np.abs(dist, out=dist)
    return np.count_nonzero(dist < dist_m, axis=1)  # type: ignore[no-any-return]


def _is_structure(
    on_plane: NDArray[np.float64], plane: NDArray[np.float64], config: LocalizeConfig
) -> bool:
    """A plane after the first is structure when its points cover ``min_structure_area_m2``
    (cells three voxels wide in the plane that hold any) or its largest connected patch spans
    more than ``min_structure_extent_m``. The area alone keeps a small table whose top its
    objects cut into patches of under 0.8 m (0.44 m2 covered, where the flat faces and slices
    of objects rejected in the test scenes cover 0.15 m2 at most)."""
    cell_m = 3 * config.voxel_m
    xy = plane_coords(on_plane, plane)[0]
    cell = np.floor((xy - column_min(xy)) / cell_m).astype(np.int64)
    covered = np.unique(cell[:, 0] * (int(cell[:, 1].max(initial=0)) + 1) + cell[:, 1]).size
    if covered * cell_m**2 >= config.min_structure_area_m2:
        return True
    return _largest_patch_extent(on_plane, xy, cell_m) > config.min_structure_extent_m


def _largest_patch_extent(
    on_plane: NDArray[np.float64], xy: NDArray[np.float64], cell_m: float
) -> float:
    """Return the largest side of the box of the biggest connected patch of plane voxels.

    ``xy`` (N, 2): the voxels' coordinates along the plane. Computed on a grid of ``cell_m``
    cells (three voxels wide), grown by one cell (gaps under ~6-9 cm join): a structure
    measure, cheap.
    """
    patch = mask_rows(on_plane, largest_patch(xy, cell_m, grow=1))
    if len(patch) == 0:
        return 0.0
    return float((column_max(patch) - column_min(patch)).max())


def plane_coords(
    points: NDArray[np.floating], plane: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return (N, 2) coordinates along ``plane`` (a, b, c, d; unit normal) and (N,) heights
    above it of ``points`` (N, 3)."""
    n = [float(v) for v in plane[:3]]
    # u = normal x helper, v = normal x u, written out (np.cross costs more on 3-vectors)
    if abs(n[0]) < 0.9:  # helper x
        u = [0.0, n[2], -n[1]]
    else:  # helper z
        u = [n[1], -n[0], 0.0]
    length = (u[0] ** 2 + u[1] ** 2 + u[2] ** 2) ** 0.5
    u = [c / length for c in u]
    v = [n[1] * u[2] - n[2] * u[1], n[2] * u[0] - n[0] * u[2], n[0] * u[1] - n[1] * u[0]]
    coords = np.asarray(points, np.float64) @ np.array([u, v, n]).T  # (N, 3): u, v, height
    return coords[:, :2], coords[:, 2] + float(plane[3])


def largest_patch(xy: NDArray[np.float64], cell_m: float, *, grow: int = 0) -> NDArray[np.bool_]:
    """(N,) True for the points of ``xy`` (N, 2) in the largest connected patch of a grid.

    Cells of ``cell_m`` holding points, 8-connected; ``grow`` cells of dilation first (as
    ``ndimage.binary_dilation`` with a 3x3 square ``grow`` times, then ``ndimage.label``)
    join cells up to ``2 grow + 1`` apart, across gaps of up to ``2 grow`` empty cells. The
    table top, not the line where the table's plane meets a wall far behind it.
    """
    from afford_logs.geometry.components import grid_patches

    if len(xy) == 0:
        return np.zeros(0, bool)
    cell = np.floor((xy - column_min(xy)) / cell_m).astype(np.int64)
    of_point, count = grid_patches(cell, grow)
    if count <= 1:
        return np.ones(len(xy), bool)
    return of_point == np.argmax(np.bincount(of_point))  # type: ignore[no-any-return]


def _noise_band(
    points: NDArray[np.float32], dist: NDArray[np.float64], config: LocalizeConfig
) -> NDArray[np.float64]:
    """Per-point thickness of the plane to remove: its measured noise, growing with z**2.

    Stereo depth noise is sigma = k z**2; k is estimated robustly (MAD) from the points near
    the plane, and the band is ``plane_band_sigmas`` sigma, at least ``plane_min_band_m``.
    """
    z2 = points[:, 2].astype(np.float64) ** 2
    k = noise_coefficient(z2, dist, config)
    if k is None:
        k = config.plane_noise_per_m2
    return np.maximum(config.plane_min_band_m, config.plane_band_sigmas * k * z2)


def noise_coefficient(
    z2: NDArray[np.floating], dist: NDArray[np.floating], config: LocalizeConfig
) -> float | None:
    """k of the plane's depth noise sigma = k z**2, from points' squared depths ``z2`` and
    signed distances ``dist`` to it (a robust MAD over those within 3 ``plane_dist_m``), or
    None when fewer than 100 points are that near."""
    near = np.abs(dist) < 3 * config.plane_dist_m
    if np.count_nonzero(near) < 100:
        return None
    return 1.4826 * median_of(np.abs(dist[near]) / z2[near])


def _signed_distance(
    points: NDArray[np.float32], plane: NDArray[np.float64]
) -> NDArray[np.float64]:
    # float32 columns times float64 coefficients: computed in float64 (the float32 values are
    # exact in it) without a float64 copy of the whole cloud.
    p = np.asarray(points)
    a, b, c, d = (np.float64(v) for v in plane)
    return p[:, 0] * a + p[:, 1] * b + p[:, 2] * c + d  # type: ignore[no-any-return]


def localize_objects(
    points_cam: NDArray[np.float32],
    *,
    config: LocalizeConfig | None = None,
    grid: PixelGrid | None = None,
) -> list[NDArray[np.int64]]:
    """Return the row indices into ``points_cam`` (N, 3) of each object found, largest first."""
    return list(localize(points_cam, config=config, grid=grid).objects)


def localize(
    points_cam: NDArray[np.float32],
    *,
    config: LocalizeConfig | None = None,
    grid: PixelGrid | None = None,
) -> Localization:
    """Find the objects of ``points_cam`` (N, 3) and the plane they stand on (see the module).

    ``grid``: where each point is on its depth image, which the image localizer (the
    default, ``config.localizer``) needs; ``Localizer.DBSCAN`` works on any cloud. Raises
    ValueError when the image localizer is asked for without a grid.
    """
    cfg = config or LocalizeConfig()
    if cfg.localizer is Localizer.IMAGE:
        if grid is None:
            raise ValueError(
                "the image localizer needs the pixel grid of the points (grid=PixelGrid(...)); "
                "use LocalizeConfig(localizer=Localizer.DBSCAN) for an unorganised cloud"
            )
        from afford_logs.geometry.localize_image import localize_image

        return localize_image(points_cam, grid=grid, config=cfg)
    return _localize_dbscan(points_cam, cfg)


def valid_rows(points: NDArray[np.float32], config: LocalizeConfig) -> NDArray[np.int64]:
    """Rows of ``points`` (N, 3) that are finite, in the depth range and in the crop box."""
    return np.flatnonzero(valid_mask(points, config))


def valid_mask(
    points: NDArray[np.float32], config: LocalizeConfig, *, z: NDArray[np.float32] | None = None
) -> NDArray[np.bool_]:
    """(N,) True for the rows of :func:`valid_rows`. ``z``: ``points[:, 2]`` as a contiguous
    array, when the caller has it."""
    # column by column: an (N, 3) .all(axis=1) costs ten times as much; comparisons on a
    # strided column a dozen times as much as on a contiguous copy of it
    x, y = points[:, 0], points[:, 1]
    z = np.ascontiguousarray(points[:, 2]) if z is None else z
    keep = z >= config.depth_range_m[0]  # False for NaN
    keep &= z <= config.depth_range_m[1]  # and for inf
    keep &= np.isfinite(x)
    keep &= np.isfinite(y)
    if config.crop_box is not None:
        for k, col in enumerate((x, y, z)):
            col = np.ascontiguousarray(col)
            keep &= (col >= config.crop_box[0][k]) & (col <= config.crop_box[1][k])
    return keep


def in_support_cone(plane: NDArray[np.float64], config: LocalizeConfig) -> bool:
    """``plane``'s unit normal (towards the camera) is within ``support_cone_deg`` of the
    camera's up, -y: the cone a support must lie in (:mod:`afford_logs.geometry.support`)."""
    return bool(-plane[1] >= np.cos(np.radians(config.support_cone_deg)))


def structure_planes(
    voxels: NDArray[np.float32], config: LocalizeConfig, *, shortlist: int | None = None
) -> list[tuple[NDArray[np.float64], bool]]:
    """Fit the structure planes of a scene's ``voxels`` (M, 3): ``(plane, is_support_like)``.

    Up to ``max_planes``, each fitted on the voxels the planes before it left. The first
    plane within ``support_cone_deg`` of the camera's up (the cone a support must be in, see
    :mod:`afford_logs.geometry.support`), and any parallel to it (a table top above the
    floor), is support-like: it goes with all beyond it (floor past the table edge, table
    legs); other structure (walls) only with its noise band, since objects may stand in front
    of or behind it. A wall larger in view than the table is fitted first and is not the
    reference: taking the first plane as it (as before 2026-12-24) left the table and the
    floor only their bands, the floor under the table's edge joined the objects and none
    stood on the table (12 of 20 frames of a scene with a wall behind the table lost both
    objects). Until a plane is within the cone, and where none is (a camera looking straight
    down, a room corner), the first plane is the reference, as before. ``shortlist``: see
    :func:`_ransac_plane`.
    """
    cos_parallel = np.cos(np.radians(10))
    voxel_keep = np.ones(len(voxels), bool)
    planes: list[tuple[NDArray[np.float64], bool]] = []
    removed: list[NDArray[np.float64]] = []
    first: NDArray[np.float64] | None = None  # the reference until a plane is in the cone
    reference: NDArray[np.float64] | None = None  # the first plane within the support cone
    for _ in range(config.max_planes):
        plane = _fit_plane(
            mask_rows(voxels, voxel_keep), config, removed=removed, shortlist=shortlist
        )
        if plane is None:
            break
        unit = plane[:3] / np.linalg.norm(plane[:3])
        in_cone = in_support_cone(unit, config)
        if first is None:
            first, support = unit, True  # beyond a wall lies nothing the camera sees
            if in_cone:
                reference = unit
        elif reference is None and in_cone:
            reference, support = unit, True
        else:
            support = abs(float(unit @ (first if reference is None else reference))) > cos_parallel
            if support and _slices_objects(voxels, plane, voxel_keep, planes, config):
                break  # a plane through objects, not a higher table: no more structure
        removed.append(plane)
        planes.append((plane, support))
        voxel_keep &= off_structure(voxels, [(plane, support)], config)
    if reference is not None and first is not reference:  # a wall came first: its band only
        planes = [
            (p, bool(abs(float(p[:3] @ reference)) / np.linalg.norm(p[:3]) > cos_parallel))
            for p, _ in planes
        ]
    return planes


def off_structure(
    points: NDArray[np.float32],
    planes: list[tuple[NDArray[np.float64], bool]],
    config: LocalizeConfig,
) -> NDArray[np.bool_]:
    """(N,) True for the points of ``points`` (N, 3) that none of ``planes`` removes."""
    keep = np.ones(len(points), bool)
    for plane, support in planes:
        dist = _signed_distance(points, plane)
        band = _noise_band(points, dist, config)
        keep &= dist > band if support else np.abs(dist) > band
    return keep


def _localize_dbscan(points_cam: NDArray[np.float32], cfg: LocalizeConfig) -> Localization:
    """Voxels, structure planes removed, DBSCAN on the voxels left (``Localizer.DBSCAN``)."""
    import open3d as o3d

    from afford_logs.geometry.support import with_support

    pts = np.asarray(points_cam, np.float32).reshape(-1, 3)
    rows = valid_rows(pts, cfg)
    if rows.size < cfg.min_points:
        return Localization(objects=())
    sub = pts[rows]
    voxels, inverse = voxelize(sub, cfg.voxel_m)
    planes = structure_planes(voxels, cfg)
    removed = [plane for plane, _ in planes]
    voxel_keep = off_structure(voxels, planes, cfg)
    point_keep = off_structure(sub, planes, cfg)
    kept_voxels = np.flatnonzero(voxel_keep)
    if kept_voxels.size < cfg.cluster_min_voxels:
        return with_support((), removed, pts, cfg)

    pcd = o3d.geometry.PointCloud(
        o3d.utility.Vector3dVector(voxels[kept_voxels].astype(np.float64))
    )
    voxel_label = np.full(len(voxels), -1, np.int64)
    voxel_label[kept_voxels] = np.asarray(
        pcd.cluster_dbscan(eps=cfg.cluster_eps_m, min_points=cfg.cluster_min_voxels), np.int64
    )
    point_label = voxel_label[inverse]
    point_label[~point_keep] = -1
    point_label = merge_fragments(voxels, voxel_label, point_label, cfg)
    return with_support(objects_from_labels(sub, rows, point_label, cfg), removed, pts, cfg)


def objects_from_labels(
    sub: NDArray[np.float32],
    rows: NDArray[np.int64],
    point_label: NDArray[np.int64],
    config: LocalizeConfig,
) -> tuple[NDArray[np.int64], ...]:
    """Group ``rows`` (K,) by ``point_label`` (K,), -1 none; filter, largest first.

    ``sub`` (K, 3) are the points of ``rows``; groups are kept when they have ``min_points``
    and the largest side of their box is within the extent bounds, ``max_objects`` at most.
    Only the groups large enough are gathered at all (a frame has a handful, among hundreds
    of specks): each by one pass over the labels while they are few, else by one sort.
    """
    cfg = config
    labels = np.asarray(point_label, np.int64)
    labelled = labels >= 0
    if not labelled.any():
        return ()
    counts = np.bincount(labels[labelled])
    cand = np.flatnonzero(counts >= cfg.min_points)
    if cand.size == 0:
        return ()
    if cand.size <= _GATHER_BY_PASS:
        members = [np.flatnonzero(labels == k) for k in cand]
    else:
        wanted = np.zeros(len(counts), bool)
        wanted[cand] = True
        sel = np.flatnonzero(labelled & wanted[np.maximum(labels, 0)])
        order = sel[np.argsort(labels[sel], kind="stable")]
        members = np.split(order, np.cumsum(counts[cand])[:-1])
    columns = [np.ascontiguousarray(sub[:, k]) for k in range(sub.shape[1])]  # gathered fast
    extent = np.array([max(float(np.ptp(c[m])) for c in columns) for m in members], np.float64)
    good = (extent >= np.float32(cfg.min_extent_m)) & (extent <= np.float32(cfg.max_extent_m))
    chosen = [i for i in np.argsort(-counts[cand], kind="stable") if good[i]][: cfg.max_objects]
    rows = np.asarray(rows, np.int64)
    ordered = len(rows) < 2 or bool(np.all(rows[1:] > rows[:-1]))
    return tuple(rows[members[i]] if ordered else np.sort(rows[members[i]]) for i in chosen)


def _slices_objects(
    voxels: NDArray[np.float32],
    plane: NDArray[np.float64],
    keep: NDArray[np.bool_],
    found: list[tuple[NDArray[np.float64], bool]],
    config: LocalizeConfig,
) -> bool:
    """A support-parallel plane runs through objects (see the config): much lies just under
    it, or its inliers lie within ``slice_depth_m`` of a support-like plane ``found`` before
    it, above or below (a sheet of the table's noise and the objects' feet, not a higher
    table top, nor the floor under the table)."""
    dist_vox = _signed_distance(voxels, plane)
    band_vox = _noise_band(voxels, dist_vox, config)
    on = keep & (np.abs(dist_vox) <= band_vox)
    inliers = int(np.count_nonzero(on))
    for lower, support in found:
        if support and inliers:
            gap = median_of(_signed_distance(mask_rows(voxels, on), lower))
            if abs(gap) < config.slice_depth_m:
                return True
    under = keep & (dist_vox < -band_vox) & (dist_vox > -config.slice_depth_m)
    return int(np.count_nonzero(under)) > config.slice_ratio * max(inliers, 1)


def merge_fragments(
    voxels: NDArray[np.float32],
    voxel_label: NDArray[np.int64],
    point_label: NDArray[np.int64],
    config: LocalizeConfig,
) -> NDArray[np.int64]:
    """Relabel small clusters that lie next to a much larger one (see LocalizeConfig)."""
    # pykdtree's KD-tree (float64, exact as scipy's), not open3d's or scipy's: the
    # depth-image localizer then loads neither (0.7 s and 0.4 s to import)
    from afford_logs.geometry.kdtree import kd_tree

    if point_label.max(initial=-1) < 1:
        return point_label
    size = np.bincount(point_label[point_label >= 0])  # points per cluster
    small = np.flatnonzero((size > 0) & (size < config.merge_max_points))
    big = np.flatnonzero(size >= config.merge_max_points)
    if small.size == 0 or big.size == 0:
        return point_label
    in_big = np.isin(voxel_label, big)
    in_small = np.isin(voxel_label, small)
    if not in_big.any() or not in_small.any():  # (voxels given near the fragments only)
        return point_label
    big_voxels = np.ascontiguousarray(mask_rows(voxels, in_big), np.float32)
    small_voxels = np.ascontiguousarray(mask_rows(voxels, in_small), np.float32)
    _, idx = kd_tree(big_voxels.astype(np.float64)).query(small_voxels.astype(np.float64), k=1)
    idx = np.asarray(idx, np.int64)
    near_label = voxel_label[in_big][idx]
    dist = np.sqrt(np.square(small_voxels - take_rows(big_voxels, idx)).sum(axis=1))  # exact pair
    own = voxel_label[in_small]
    # each fragment's voxel nearest to a big cluster (the first of equals, as argmin): sorted
    # by fragment, then distance (a stable sort keeps the voxels' order among equals)
    order = np.lexsort((dist, own))
    first = order[np.r_[True, own[order][1:] != own[order][:-1]]]
    frag, target = own[first], near_label[first]
    joins = (dist[first] < config.merge_gap_m) & (size[frag] < config.merge_ratio * size[target])
    mapping = np.arange(len(size))
    mapping[frag[joins]] = target[joins]
    out = point_label.copy()
    labelled = out >= 0
    out[labelled] = mapping[out[labelled]]
    return out


class CentroidTracker:
    """Give each object an id that stays the same over frames while it stays near.

    Greedy matching on centroid distance (closest pairs first) within ``gate_m``; an unmatched
    centroid opens a new id (1, 2, ...; 0 is reserved for background); a track not seen for
    more than ``max_age`` frames is forgotten.
    """

    def __init__(self, *, gate_m: float = 0.15, max_age: int = 10) -> None:
        self.gate_m = gate_m
        self.max_age = max_age
        self._ids: list[int] = []
        self._centroids = np.zeros((0, 3), np.float64)
        self._age: list[int] = []
        self._next_id = 1

    def assign(self, centroids: NDArray[np.float32]) -> list[int]:
        """Return one id per row of ``centroids`` (K, 3) and update the tracks."""
        cur = np.asarray(centroids, np.float64).reshape(-1, 3)
        out = [0] * len(cur)
        matched_tracks: set[int] = set()
        if len(cur) and len(self._ids):
            dist = np.linalg.norm(cur[:, None, :] - self._centroids[None, :, :], axis=2)  # (K, T)
            used_rows: set[int] = set()
            for flat in np.argsort(dist, axis=None):
                r, t = divmod(int(flat), dist.shape[1])
                if dist[r, t] > self.gate_m:
                    break
                if r in used_rows or t in matched_tracks:
                    continue
                used_rows.add(r)
                matched_tracks.add(t)
                out[r] = self._ids[t]
                self._centroids[t] = cur[r]
                self._age[t] = 0
        for t in range(len(self._ids)):
            if t not in matched_tracks:
                self._age[t] += 1
        for r in range(len(cur)):
            if out[r] == 0:
                out[r] = self._next_id
                self._next_id += 1
                self._ids.append(out[r])
                self._centroids = np.vstack([self._centroids, cur[r]])
                self._age.append(0)
        alive = [t for t in range(len(self._ids)) if self._age[t] <= self.max_age]
        self._ids = [self._ids[t] for t in alive]
        self._centroids = self._centroids[alive].reshape(-1, 3)
        self._age = [self._age[t] for t in alive]
        return out
