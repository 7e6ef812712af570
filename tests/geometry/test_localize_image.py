"""The image localizer's own parts: depth steps on the pixel grid, and the real D435 frame.

The behaviours it shares with the DBSCAN localizer (filters, merging, support) are tested on
both in test_localize.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from afford_logs.geometry.localize import LocalizeConfig, Localizer, PixelGrid, localize
from afford_logs.geometry.localize_image import _components


def _label_image(depth: np.ndarray, cfg: LocalizeConfig) -> np.ndarray:
    """(H, W) region of each pixel of ``depth`` > 0 by the localizer's components, 0 none."""
    pix = np.flatnonzero(depth > 0)
    labels = np.zeros(depth.size, np.int64)
    labels[pix] = _components(pix, depth.reshape(-1)[pix], depth.shape, cfg) + 1
    return labels.reshape(depth.shape)


def _two_squares(far_m: float) -> np.ndarray:
    """A 60x80 depth image: a square at 1 m touching (in the image) a square at ``far_m``."""
    depth = np.zeros((60, 80), np.float32)
    depth[10:50, 10:40] = 1.0
    depth[10:50, 40:70] = far_m
    return depth


def test_a_depth_step_cuts_touching_regions_a_smooth_surface_does_not() -> None:
    cfg = LocalizeConfig()
    step = _label_image(_two_squares(1.10), cfg)
    assert step[30, 20] > 0 and step[30, 60] > 0 and step[30, 20] != step[30, 60]
    assert (step[10:50, 10:70] > 0).all()  # every pixel labelled, the rims too
    smooth = _label_image(_two_squares(1.005), cfg)
    assert len(np.unique(smooth[smooth > 0])) == 1


def test_a_slanted_surface_is_one_region_though_its_ends_are_far_apart() -> None:
    """Neighbours step by 1 cm along a ramp from 1.0 to 1.5 m: no single step is a jump."""
    depth = np.zeros((60, 80), np.float32)
    depth[10:50, 15:65] = np.linspace(1.0, 1.5, 50, dtype=np.float32)[None, :]
    labels = _label_image(depth, LocalizeConfig())
    assert len(np.unique(labels[labels > 0])) == 1
    assert (labels[10:50, 15:65] > 0).all()
    # the same ramp cut by a 10 cm step in the middle is two
    depth[10:50, 40:65] += 0.1
    labels = _label_image(depth, LocalizeConfig())
    assert len(np.unique(labels[labels > 0])) == 2


def test_the_real_frame_gives_the_objects_of_the_dbscan_localizer(real_bag: object) -> None:
    """The D435 room corner: the backpack and the chair come out of both, as the same pixels."""
    from afford_logs.geometry.deproject import deproject
    from afford_logs.io.bags import open_recording

    with open_recording(real_bag) as rec:  # type: ignore[arg-type]
        frame = next(iter(rec.depth_frames()))
    pts, pix = deproject(frame.depth_m, frame.intrinsics)
    grid = PixelGrid(index=pix, shape=frame.depth_m.shape)
    image = localize(pts, config=LocalizeConfig(localizer=Localizer.IMAGE), grid=grid)
    dbscan = localize(pts, config=LocalizeConfig(localizer=Localizer.DBSCAN))
    # the two largest of dbscan (the backpack at ~1.4 m, the chair's back at ~0.5 m) are each
    # mostly one object of the image localizer
    for rows in dbscan.objects[:2]:
        best = max(np.intersect1d(rows, o).size / rows.size for o in image.objects)
        assert best >= 0.6, best
    backpack = image.objects[0]
    assert len(backpack) > 10_000 and 1.2 < float(np.median(pts[backpack, 2])) < 1.6


def _brute_force_components(depth: np.ndarray, eps: float) -> np.ndarray:
    """(H, W) components of the pixel graph, every joined 8-neighbour pair an edge (0 none)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    h, w = depth.shape
    node = np.full((h, w), -1, np.int64)
    fg = depth > 0
    node[fg] = np.arange(int(fg.sum()))
    src, dst = [], []
    for dr, dc in ((0, 1), (1, -1), (1, 0), (1, 1)):
        for r in range(h - dr):
            for c in range(max(0, -dc), min(w, w - dc)):
                a, b = node[r, c], node[r + dr, c + dc]
                if a >= 0 and b >= 0 and abs(depth[r, c] - depth[r + dr, c + dc]) < eps:
                    src.append(a)
                    dst.append(b)
    n = int(fg.sum())
    graph = coo_matrix((np.ones(len(src)), (src, dst)), shape=(n, n))
    out = np.zeros((h, w), np.int64)
    out[fg] = connected_components(graph, directed=False)[1] + 1
    return out


def test_the_run_graph_gives_the_components_of_the_pixel_graph() -> None:
    """Runs along the rows and the joins between them: the same regions as every pixel pair,
    numbered the same way, on depth images full of steps, holes and diagonal contacts."""
    from afford_logs.geometry.localize_image import _pixel_components

    rng = np.random.default_rng(3)
    cfg = LocalizeConfig()
    for trial in range(6):
        h, w = 24, 31
        # depths whose neighbours differ by about the joining distance: many pairs on
        # either side of it, runs that touch several runs below them
        depth = (1.0 + rng.uniform(0.0, 0.12, size=(h, w))).astype(np.float32)
        depth[rng.random((h, w)) < 0.15] = 0.0  # holes
        if trial % 2:  # smooth patches too
            depth[5:15, 5:20] = np.linspace(1.0, 1.3, 15, dtype=np.float32)[None, :]
        pix = np.flatnonzero(depth > 0)
        pw = w + 4
        node_img = np.full((h + 4) * pw, -2, np.int32)
        node_img.reshape(h + 4, pw)[2:-2, 2:-2] = -1
        r, c = np.divmod(pix, w)
        at = (r + 2) * pw + (c + 2)
        node_img[at] = np.arange(len(pix), dtype=np.int32)
        got = _pixel_components(node_img, at, depth.reshape(-1)[pix], pw, np.float32(0.045))
        want = _brute_force_components(depth, cfg.cluster_eps_m).reshape(-1)[pix] - 1
        assert np.array_equal(got, want), trial


def test_merging_only_near_the_fragments_is_merging_everything(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The voxels far from every fragment change nothing: the same labels with all voxels."""
    import afford_logs.geometry.localize_image as li

    rng = np.random.default_rng(5)
    cfg = LocalizeConfig()

    def box(n: int, low: list[float], high: list[float]) -> np.ndarray:
        return rng.uniform(low, high, (n, 3))

    big = box(3000, [-0.1, -0.1, 0.9], [0.1, 0.1, 1.1])
    other = box(2500, [0.5, -0.1, 1.1], [0.7, 0.1, 1.3])
    near = box(90, [-0.02, 0.14, 0.99], [0.02, 0.15, 1.01])  # 4 cm off the first
    far = box(80, [0.3, 0.5, 1.1], [0.32, 0.52, 1.12])  # a speck far from both
    chain = box(70, [-0.02, 0.19, 0.99], [0.02, 0.2, 1.01])  # 4 cm off the fragment, 9 off it
    points = np.concatenate([big, other, near, far, chain]).astype(np.float32)
    label = np.repeat(np.arange(5), [3000, 2500, 90, 80, 70])
    restricted = li._merge(points, label.copy(), cfg)
    monkeypatch.setattr(li, "_near_fragments", lambda p, f, c: np.ones(len(p), bool))
    everything = li._merge(points, label.copy(), cfg)
    assert np.array_equal(restricted, everything)
    assert restricted[3000 + 2500] == 0  # the fragment joined the object
    assert restricted[-1] == 0  # and the piece beyond it followed
    assert restricted[3000 + 2500 + 90] == 3  # the far speck did not


def test_a_small_depth_image_still_finds_its_object() -> None:
    """96x72 (a thumbnail stream): the pixel subgrid holds a few hundred points, too few to
    measure the planes' noise or the table's extent on, so the whole cloud is used."""
    from afford_logs.data.scenes import SceneConfig, render_frames
    from afford_logs.geometry.crops import FrameCropper

    frames = list(render_frames(SceneConfig(frames=10, objects=1, seed=4, width=96, height=72)))
    cropper = FrameCropper()
    found = sum(1 for frame in frames if cropper.crops(frame)[2])
    assert found >= 8, found


def test_the_plane_subgrid_holds_the_same_pixels_at_any_resolution() -> None:
    """The default stride keeps about ``plane_probe_pixels`` pixels on the subgrid (the plane
    fit's cost does not grow with the image); an explicit ``plane_stride`` is taken as is."""
    from afford_logs.geometry.localize_image import _subgrid_rows

    cfg = LocalizeConfig()
    strides = {}
    for height, width in ((240, 320), (480, 640), (720, 1280), (72, 96)):
        stride = cfg.stride_for(height, width)
        pixel = np.arange(height * width, dtype=np.int64)
        held = len(_subgrid_rows(pixel, height, width, stride))
        assert held >= cfg.plane_probe_pixels or stride == 1, (height, width, held)
        assert stride == 1 or held < 4 * cfg.plane_probe_pixels, (height, width, held)
        strides[width] = stride
    assert strides == {320: 3, 640: 6, 1280: 10, 96: 1}
    assert LocalizeConfig(plane_stride=4).stride_for(480, 640) == 4


def test_a_grid_known_ascending_gives_the_objects_of_a_checked_one() -> None:
    """``PixelGrid(ascending=True)`` (deproject's raster order, as infer passes it) skips the
    order check and finds the same objects and support as a grid whose order is checked."""
    from afford_logs.data.scenes import SceneConfig, build_scene
    from afford_logs.geometry.deproject import deproject

    frame = build_scene(SceneConfig(frames=1, objects=3, seed=7002)).render(0).frame
    pts, pix = deproject(frame.depth_m, frame.intrinsics)
    shape = frame.depth_m.shape
    checked = localize(pts, grid=PixelGrid(index=pix, shape=shape))
    known = localize(pts, grid=PixelGrid(index=pix, shape=shape, ascending=True))
    assert len(checked.objects) == len(known.objects) == 3
    assert all(np.array_equal(a, b) for a, b in zip(checked.objects, known.objects, strict=True))
    np.testing.assert_array_equal(checked.support_normal, known.support_normal)
