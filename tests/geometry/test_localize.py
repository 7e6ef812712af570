"""Localization on generated clouds (a table plane with blobs) and tracking of centroids.

Every localization test runs on both localizers: ``dbscan`` on the generated cloud as it
is, ``image`` on the same cloud as a depth camera at the origin sees it (the nearest point
per pixel, deprojected again: an organised cloud with its pixel grid).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from afford_logs.geometry.localize import (
    CentroidTracker,
    Localization,
    LocalizeConfig,
    Localizer,
    PixelGrid,
    localize,
    localize_objects,
    voxelize,
)
from afford_logs.types import Intrinsics

BOTH = pytest.mark.parametrize("kind", list(Localizer), ids=lambda k: k.value)
CAMERA = Intrinsics(width=320, height=240, fx=250.0, fy=250.0, cx=160.0, cy=120.0)


def _organised(points: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray, PixelGrid]:
    """The cloud through ``CAMERA``: (points (M, 3), truth (M,), grid), nearest point per pixel.

    Each point is drawn as a 3x3-pixel splat, so that the generated clouds (random points on
    planes and in boxes) give closed surfaces, as a depth camera sees them.
    """
    from afford_logs.geometry.deproject import deproject

    w, h = CAMERA.width, CAMERA.height
    z = points[:, 2]
    front = np.flatnonzero(z > 0.05)
    u = np.round(points[front, 0] / z[front] * CAMERA.fx + CAMERA.cx).astype(np.int64)
    v = np.round(points[front, 1] / z[front] * CAMERA.fy + CAMERA.cy).astype(np.int64)
    du, dv = (a.reshape(-1) for a in np.meshgrid([-1, 0, 1], [-1, 0, 1]))
    u, v = (u[:, None] + du).reshape(-1), (v[:, None] + dv).reshape(-1)
    src = np.repeat(front, du.size)
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    src, pixel = src[inside], (v * w + u)[inside]
    order = np.lexsort((z[src], pixel))  # by pixel, nearest first
    first = order[np.r_[True, pixel[order][1:] != pixel[order][:-1]]]
    depth = np.zeros(h * w, np.float32)
    depth[pixel[first]] = z[src[first]]
    label = np.zeros(h * w, np.int64)
    label[pixel[first]] = truth[src[first]]
    pts, pix = deproject(depth.reshape(h, w), CAMERA)
    return pts, label[pix], PixelGrid(index=pix, shape=(h, w))


def _run(
    kind: Localizer, points: np.ndarray, truth: np.ndarray, **config: Any
) -> tuple[Localization, np.ndarray, np.ndarray]:
    """Localize with ``kind``: (result, truth of its rows, the points it ran on)."""
    cfg = LocalizeConfig(localizer=kind, **config)
    if kind is Localizer.DBSCAN:
        return localize(points, config=cfg), truth, points
    pts, lab, grid = _organised(points, truth)
    return localize(pts, config=cfg, grid=grid), lab, pts


def _table_scene(
    rng: np.random.Generator, centres: list[tuple[float, float]], *, floor: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """A tilted camera looking at a table (y = 0.3 plane below the camera) with boxes on it.

    Returns (points (N, 3), truth (N,)): 0 for table/floor, k for the k-th object.
    """
    parts, truth = [], []
    # Table: y = 0.3 (camera optical frame, y down), x in [-0.6, 0.6], z in [0.5, 1.5].
    n = 60_000
    table = np.c_[rng.uniform(-0.6, 0.6, n), np.full(n, 0.3), rng.uniform(0.5, 1.5, n)]
    table[:, 1] += rng.normal(0, 0.002, n)
    parts.append(table)
    truth.append(np.zeros(n, int))
    if floor:  # seen past the table's far edge, 0.75 m lower
        m = 20_000
        fl = np.c_[rng.uniform(-1.0, 1.0, m), np.full(m, 1.05), rng.uniform(1.6, 2.5, m)]
        parts.append(fl)
        truth.append(np.zeros(m, int))
    for k, (x, z) in enumerate(centres, start=1):
        m = 3000
        size = np.array([0.08, 0.12, 0.08])
        blob = rng.uniform(-0.5, 0.5, (m, 3)) * size + np.array([x, 0.3 - 0.06 - 0.002, z])
        parts.append(blob)
        truth.append(np.full(m, k))
    pts = np.concatenate(parts).astype(np.float32)
    lab = np.concatenate(truth)
    perm = rng.permutation(len(pts))
    return pts[perm], lab[perm]


def test_voxelize_maps_every_point_to_its_voxel() -> None:
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 0.1, (5000, 3)).astype(np.float32)
    centroids, inverse = voxelize(pts, 0.02)
    assert inverse.shape == (5000,)
    assert len(centroids) <= 125
    # every point lies in the same 2 cm cell as its voxel's centroid
    assert (np.floor(pts / 0.02) == np.floor(centroids[inverse] / 0.02)).all()


@BOTH
def test_finds_blobs_on_a_table_and_drops_plane_and_floor(kind: Localizer) -> None:
    rng = np.random.default_rng(1)
    centres = [(-0.3, 0.8), (0.0, 1.0), (0.3, 1.2)]
    loc, truth, _ = _run(kind, *_table_scene(rng, centres))
    objects = loc.objects
    assert len(objects) == 3
    found = sorted(int(np.bincount(truth[o]).argmax()) for o in objects)
    assert found == [1, 2, 3]
    for rows in objects:
        lab = truth[rows]
        k = np.bincount(lab).argmax()
        assert k > 0
        # pure (no table points) and complete (almost every blob point)
        assert (lab == k).mean() > 0.97
        assert len(rows) > 0.85 * (truth == k).sum()
        assert rows.dtype == np.int64


@BOTH
def test_empty_table_gives_no_objects_floor_behind_it_removed_too(kind: Localizer) -> None:
    """Without blobs: the table is removed, and so is the floor behind it (far side)."""
    rng = np.random.default_rng(2)
    assert _run(kind, *_table_scene(rng, []))[0].objects == ()


@BOTH
def test_size_extent_depth_and_crop_filters(kind: Localizer) -> None:
    rng = np.random.default_rng(3)
    scene = _table_scene(rng, [(-0.3, 0.8), (0.3, 1.2)], floor=False)

    def found(**config: Any) -> list[int]:
        loc, truth, _ = _run(kind, *scene, **config)
        return [int(np.bincount(truth[o]).argmax()) for o in loc.objects]

    assert found(depth_range_m=(0.2, 1.0)) == [1]  # depth range cuts the far object
    assert found(crop_box=((0.0, -1.0, 0.0), (1.0, 1.0, 3.0))) == [2]  # only x > 0 kept
    # too few points, and too small an extent
    assert found(min_points=5000) == []
    assert found(max_extent_m=0.05) == []


@pytest.mark.parametrize("n", [0, 10])
def test_tiny_or_empty_input_gives_no_objects(n: int) -> None:
    pts = np.random.default_rng(0).uniform(0, 1, (n, 3)).astype(np.float32)
    pts[:, 2] += 0.5
    assert localize_objects(pts, config=LocalizeConfig(localizer=Localizer.DBSCAN)) == []
    grid = PixelGrid(index=np.arange(n, dtype=np.int64), shape=(4, 4))
    assert localize_objects(pts, grid=grid) == []


def test_the_image_localizer_needs_the_pixel_grid() -> None:
    pts, _ = _table_scene(np.random.default_rng(0), [(0.0, 1.0)])
    with pytest.raises(ValueError, match="pixel grid"):
        localize(pts)


def test_tracker_keeps_ids_across_frames_and_opens_new_ones() -> None:
    tracker = CentroidTracker(gate_m=0.1)
    a = np.array([[0.0, 0.0, 1.0], [0.3, 0.0, 1.0]], np.float32)
    assert tracker.assign(a) == [1, 2]
    # same objects, moved a little and listed in the other order
    b = np.array([[0.31, 0.0, 1.02], [0.01, 0.0, 0.99]], np.float32)
    assert tracker.assign(b) == [2, 1]
    # one disappears, a new one far away appears
    c = np.array([[0.02, 0.0, 1.0], [1.0, 0.0, 2.0]], np.float32)
    assert tracker.assign(c) == [1, 3]
    assert tracker.assign(np.zeros((0, 3), np.float32)) == []


def test_tracker_forgets_old_tracks() -> None:
    tracker = CentroidTracker(gate_m=0.1, max_age=1)
    p = np.array([[0.0, 0.0, 1.0]], np.float32)
    assert tracker.assign(p) == [1]
    tracker.assign(np.zeros((0, 3), np.float32))
    tracker.assign(np.zeros((0, 3), np.float32))
    assert tracker.assign(p) == [2]


@BOTH
def test_localizes_the_objects_of_a_rendered_tabletop_scene(kind: Localizer) -> None:
    """On a synthetic frame (ray-cast D435-like depth with noise): each object, nothing else."""
    from afford_logs.data.scenes import SceneConfig, render_frames
    from afford_logs.geometry.deproject import deproject

    frame = next(iter(render_frames(SceneConfig(frames=1, objects=3, seed=6))))
    pts, pix = deproject(frame.depth_m, frame.intrinsics)
    grid = PixelGrid(index=pix, shape=frame.depth_m.shape)
    truth = frame.ground_truth.object_ids.reshape(-1)[pix].astype(np.int64)
    config = LocalizeConfig(localizer=kind)
    objects = localize_objects(pts, config=config, grid=grid)
    sizes = np.bincount(truth)
    matched = set()
    for rows in objects:
        inter = np.bincount(truth[rows], minlength=len(sizes))
        k = int(inter[1:].argmax()) + 1
        iou = inter[k] / (len(rows) + sizes[k] - inter[k])
        assert iou >= 0.5, (k, iou)
        matched.add(k)
    assert matched == {1, 2, 3} and len(objects) == 3
    # repeatable: the same frame gives the same clusters
    again = localize_objects(pts, config=config, grid=grid)
    assert all((a == b).all() for a, b in zip(objects, again, strict=True))


@BOTH
@pytest.mark.parametrize(
    ("seed", "frames", "index"),
    [
        (7002, 1, 0),  # a piece of wall at the image border stands beside the table's plane
        (7005, 1, 0),  # a display's foot, cut from its screen by the thin neck
        (7003, 3, 1),  # a plane through a laptop's lid and a display's edge, parallel to the table
        # a sheet 2 cm over the table, 3 degrees off it (what the table's noise band left, with
        # the objects' feet), fitted as a third support-like plane: it took two objects along
        (7004, 30, 24),
        # a small table its three objects cut into patches under 0.8 m wide, 0.45 m2 covered:
        # not taken for structure, it stayed in the foreground and swallowed the objects
        (4242, 10, 9),
    ],
)
def test_rendered_scenes_that_once_gave_extra_or_lost_objects(
    kind: Localizer, seed: int, frames: int, index: int
) -> None:
    """Each object once, nothing else: room pieces off the table, feet joined, no slicing."""
    from afford_logs.data.scenes import SceneConfig, build_scene
    from afford_logs.geometry.deproject import deproject

    frame = build_scene(SceneConfig(frames=frames, objects=3, seed=seed)).render(index).frame
    pts, pix = deproject(frame.depth_m, frame.intrinsics)
    truth = frame.ground_truth.object_ids.reshape(-1)[pix].astype(np.int64)
    grid = PixelGrid(index=pix, shape=frame.depth_m.shape)
    objects = localize(pts, config=LocalizeConfig(localizer=kind), grid=grid).objects
    sizes = np.bincount(truth)
    best = []
    for rows in objects:
        inter = np.bincount(truth[rows], minlength=len(sizes))
        k = int(inter[1:].argmax()) + 1
        if inter[k] / (len(rows) + sizes[k] - inter[k]) >= 0.5:
            best.append(k)
    assert len(objects) == 3 and sorted(best) == [1, 2, 3], (len(objects), best)


@BOTH
@pytest.mark.parametrize("index", [2, 5, 13])
def test_a_wall_larger_in_view_than_the_table_does_not_hide_the_objects(
    kind: Localizer, index: int
) -> None:
    """Seed 1: a wall behind the table is the largest plane in these frames. Taken as the
    reference of support-like planes, it left the table and the floor only their noise bands;
    the floor past the table's edge stayed in the foreground and no object stood on the
    table: both objects were lost, in 12 of the 20 frames."""
    from afford_logs.data.scenes import SceneConfig, build_scene
    from afford_logs.geometry.deproject import deproject

    frame = build_scene(SceneConfig(frames=20, objects=2, seed=1)).render(index).frame
    pts, pix = deproject(frame.depth_m, frame.intrinsics)
    truth = frame.ground_truth.object_ids.reshape(-1)[pix].astype(np.int64)
    grid = PixelGrid(index=pix, shape=frame.depth_m.shape)
    found = localize(pts, config=LocalizeConfig(localizer=kind), grid=grid)
    assert found.has_support and -found.support_normal[1] > 0.7  # the table, not the wall
    sizes = np.bincount(truth)
    best = []
    for rows in found.objects:
        inter = np.bincount(truth[rows], minlength=len(sizes))
        k = int(inter[1:].argmax()) + 1
        if inter[k] / (len(rows) + sizes[k] - inter[k]) >= 0.5:
            best.append(k)
    assert len(found.objects) == 2 and sorted(best) == [1, 2], (len(found.objects), best)


@BOTH
def test_small_fragment_next_to_a_big_object_joins_it(kind: Localizer) -> None:
    rng = np.random.default_rng(5)
    pts, truth = _table_scene(rng, [(0.0, 1.0)], floor=False)
    # a 300-point piece of object 1 floating 5 cm above it (cut off by a stereo shadow): beyond
    # the clustering distance (4.5 cm), within the merge gap (6 cm)
    piece = rng.uniform(-0.5, 0.5, (300, 3)) * [0.04, 0.02, 0.04] + [0.0, 0.116, 1.0]
    far = rng.uniform(-0.5, 0.5, (300, 3)) * [0.04, 0.04, 0.04] + [0.4, 0.3 - 0.03, 1.0]
    pts = np.vstack([pts, piece, far]).astype(np.float32)
    truth = np.r_[truth, np.ones(300, int), np.full(300, 2)]
    # the test camera sees object 1 as ~750 pixels: "small" is below 400 points here
    small = {"merge_max_points": 400, "min_points": 100}
    loc, lab, _ = _run(kind, pts, truth, **small)
    labels = sorted((int(np.bincount(lab[o]).argmax()), len(o)) for o in loc.objects)
    assert [k for k, _ in labels] == [1, 2]  # the piece merged, the separate small object kept
    assert labels[0][1] > 0.9 * (lab == 1).sum()
    assert len(_run(kind, pts, truth, merge_gap_m=0.0, **small)[0].objects) == 3


def _rotation_about_z(deg: float) -> np.ndarray:
    """Rotation about the optical axis (a camera roll) by ``deg`` degrees."""
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


@BOTH
def test_localization_returns_the_table_as_support_with_its_upward_normal(
    kind: Localizer,
) -> None:
    scene = _table_scene(np.random.default_rng(7), [(-0.3, 0.8), (0.3, 1.2)])
    loc, truth, pts = _run(kind, *scene)
    assert [int(np.bincount(truth[o]).argmax()) for o in loc.objects] in ([1, 2], [2, 1])
    assert loc.has_support
    # the table is y = 0.3 below the camera: normal -y (up, towards the camera), offset 0.3
    np.testing.assert_allclose(loc.support_normal, [0.0, -1.0, 0.0], atol=0.01)
    assert loc.support_offset == pytest.approx(0.3, abs=0.005)
    # the list entry point: the same groups
    grid = None if kind is Localizer.DBSCAN else _organised(*scene)[2]
    old = localize_objects(pts, config=LocalizeConfig(localizer=kind), grid=grid)
    assert len(old) == len(loc.objects)
    assert all((a == b).all() for a, b in zip(old, loc.objects, strict=True))


@BOTH
def test_a_wall_is_never_the_support_even_when_it_is_the_biggest_plane(kind: Localizer) -> None:
    """A room corner: a big wall facing the camera and a smaller floor under a box."""
    rng = np.random.default_rng(8)
    n = 80_000
    wall = np.c_[rng.uniform(-1.5, 1.5, n), rng.uniform(-1.0, 0.6, n), np.full(n, 2.0)]
    m = 25_000
    floor = np.c_[rng.uniform(-1.0, 1.0, m), np.full(m, 0.6), rng.uniform(0.8, 1.95, m)]
    box = rng.uniform(-0.5, 0.5, (4000, 3)) * [0.2, 0.2, 0.2] + [0.0, 0.6 - 0.1 - 0.003, 1.4]
    pts = np.vstack([wall, floor, box]).astype(np.float32)
    pts += rng.normal(0, 0.001, pts.shape).astype(np.float32)
    truth = np.r_[np.zeros(n + m, int), np.ones(4000, int)]
    loc = _run(kind, pts, truth)[0]
    assert len(loc.objects) == 1
    np.testing.assert_allclose(loc.support_normal, [0.0, -1.0, 0.0], atol=0.01)
    # without the floor, only the wall is left: no support at all (not the wall)
    alone = np.vstack([wall, box]).astype(np.float32)
    loc_wall = _run(kind, alone, np.r_[np.zeros(n, int), np.ones(4000, int)])[0]
    assert len(loc_wall.objects) == 1 and not loc_wall.has_support
    assert loc_wall.support_offset is None


@BOTH
def test_support_is_the_plane_under_the_objects_table_before_floor_and_rolled(
    kind: Localizer,
) -> None:
    """A rolled camera sees table and floor tilted: the table (nearest under the boxes) wins."""
    rng = np.random.default_rng(9)
    pts, truth = _table_scene(rng, [(0.0, 1.0)])
    roll = _rotation_about_z(25.0)
    loc = _run(kind, (pts @ roll.T).astype(np.float32), truth)[0]
    assert len(loc.objects) == 1
    np.testing.assert_allclose(loc.support_normal, roll @ [0.0, -1.0, 0.0], atol=0.01)
    assert loc.support_offset == pytest.approx(0.3, abs=0.005)  # the table, not the floor
    # a support is looked for in a cone around -y: the same scene upside down has none
    flipped = _run(kind, (pts @ _rotation_about_z(180.0).T).astype(np.float32), truth)[0]
    assert not flipped.has_support


@BOTH
def test_support_of_the_real_recording_is_not_a_wall(real_bag: object, kind: Localizer) -> None:
    """The real D435 room corner: the walls are the biggest planes and are never the support."""
    from afford_logs.geometry.deproject import deproject
    from afford_logs.io.bags import open_recording

    with open_recording(real_bag) as rec:  # type: ignore[arg-type]
        frame = next(iter(rec.depth_frames()))
    pts, pix = deproject(frame.depth_m, frame.intrinsics)
    grid = PixelGrid(index=pix, shape=frame.depth_m.shape)
    loc = localize(pts, config=LocalizeConfig(localizer=kind), grid=grid)
    assert loc.objects
    if loc.has_support:
        cone = np.degrees(np.arccos(-loc.support_normal[1]))
        assert cone < 60.0  # a floor or seat seen from a level camera, never a wall (~90)


def test_a_ransac_shortlist_finds_the_planes_of_full_scoring() -> None:
    """The image localizer's shortlist (candidates prescreened on 512 voxels): same planes."""
    from afford_logs.geometry.localize import structure_planes

    rng = np.random.default_rng(11)
    wall = np.c_[
        rng.uniform(-1.5, 1.5, 60_000), rng.uniform(-1.0, 0.6, 60_000), np.full(60_000, 2.0)
    ]
    floor = np.c_[
        rng.uniform(-1.0, 1.0, 30_000), np.full(30_000, 0.6), rng.uniform(0.8, 1.95, 30_000)
    ]
    pts = np.vstack([wall, floor]) + rng.normal(0, 0.002, (90_000, 3))
    voxels, _ = voxelize(pts.astype(np.float32), 0.02)
    full = structure_planes(voxels, LocalizeConfig())
    short = structure_planes(voxels, LocalizeConfig(), shortlist=32)
    assert len(full) == len(short) == 2  # the wall and the floor
    for (a, support_a), (b, support_b) in zip(full, short, strict=True):
        np.testing.assert_allclose(a, b, atol=2e-3)
        assert support_a == support_b


@pytest.mark.parametrize("high", [50, 10**6, 2**62])
def test_voxel_key_groups_are_numpy_unique_s(high: int) -> None:
    """The voxelizer's one-sort grouping gives np.unique's inverse and counts, keys large
    enough to overflow key * N included (np.unique itself then)."""
    from afford_logs.geometry.localize import _group_keys

    flat = np.random.default_rng(4).integers(0, high, 5000, dtype=np.int64)
    inverse, counts = _group_keys(flat)
    _, want_inverse, want_counts = np.unique(flat, return_inverse=True, return_counts=True)
    np.testing.assert_array_equal(inverse, want_inverse.reshape(-1))
    np.testing.assert_array_equal(counts, want_counts)


def test_median_of_and_quantiles_of_are_numpys_to_the_bit() -> None:
    """The partition-based median and quantiles give np.median's and np.quantile's values
    exactly (the same floating-point steps), for odd and even sizes, ties and one value."""
    from afford_logs.geometry.localize import median_of, quantiles_of

    rng = np.random.default_rng(11)
    qs = (0.0, 0.02, 0.1, 0.5, 0.9, 0.999, 1.0)
    for n in list(range(1, 40)) + [999, 1000, 10_001]:
        for values in (
            rng.normal(0.3, 0.2, n),
            rng.integers(0, 4, n).astype(np.float64),  # ties
            rng.uniform(0, 1, n).astype(np.float32),
        ):
            assert median_of(values.copy()) == float(np.median(values)), n
            assert quantiles_of(values.copy(), qs) == [float(v) for v in np.quantile(values, qs)], n
    assert np.isnan(median_of(np.zeros(0)))


@pytest.mark.parametrize(("group", "pad"), [(1, 0), (1, 1), (6, 1), (3, 2)])
def test_cell_keys_are_the_row_major_keys_of_the_integer_cells(group: int, pad: int) -> None:
    """cell_keys gives the keys of floor(p / cell) // group, row-major over their box padded
    by ``pad``, as the int64 (N, 3) formula it replaced; float32 and float64 points."""
    from afford_logs.geometry.localize import cell_keys

    rng = np.random.default_rng(5)
    for dtype in (np.float32, np.float64):
        points = (rng.normal(0, 0.4, (5000, 3)) + [-0.3, 0.2, 1.4]).astype(dtype)
        cells = np.floor(points / 0.01).astype(np.int64) // group
        cells -= cells.min(axis=0) - pad
        dims = cells.max(axis=0) + 1 + pad
        expected = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
        flat, got_dims = cell_keys(points, 0.01, group=group, pad=pad)
        np.testing.assert_array_equal(got_dims, dims)
        np.testing.assert_array_equal(flat, expected)
    flat, dims = cell_keys(np.zeros((0, 3), np.float32), 0.01, pad=pad)
    assert flat.size == 0 and (dims == 1 + 2 * pad).all()
