"""deproject / colorize / voxel_downsample against closed-form answers."""

from __future__ import annotations

import numpy as np
import pytest

from afford_logs.geometry.deproject import colorize, deproject, project, voxel_downsample
from afford_logs.types import Intrinsics

INTR = Intrinsics(8, 6, 10.0, 12.0, 3.5, 2.5)


def test_deproject_pinhole_and_invalid_pixels():
    depth = np.full((6, 8), 2.0, np.float32)
    depth[0, 0] = 0.0
    depth[1, 1] = np.nan
    depth[2, 2] = np.inf
    depth[3, 3] = -1.0
    points, index = deproject(depth, INTR)
    assert len(points) == 48 - 4 and points.dtype == np.float32 and index.dtype == np.int64
    assert not np.isin([0, 9, 18, 27], index).any()
    rows, cols = np.divmod(index, 8)
    np.testing.assert_allclose(points[:, 0], (cols - 3.5) / 10.0 * 2.0, rtol=1e-6)
    np.testing.assert_allclose(points[:, 1], (rows - 2.5) / 12.0 * 2.0, rtol=1e-6)
    np.testing.assert_allclose(points[:, 2], 2.0)


def test_project_inverts_deproject():
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.3, 3.0, (6, 8)).astype(np.float32)
    points, index = deproject(depth, INTR)
    u, v, ok = project(points, INTR)
    assert ok.all()
    np.testing.assert_array_equal(v * 8 + u, index)


def test_colorize_through_extrinsics():
    color = np.zeros((6, 8, 3), np.uint8)
    color[..., 0] = np.arange(8)[None, :] * 30
    color[..., 1] = np.arange(6)[:, None] * 40
    depth = np.full((6, 8), 1.0, np.float32)
    points, index = deproject(depth, INTR)
    same = colorize(points, color=color, color_intrinsics=INTR, T_color_depth=None)
    rows, cols = np.divmod(index, 8)
    np.testing.assert_array_equal(same[:, 0], cols * 30)
    np.testing.assert_array_equal(same[:, 1], rows * 40)
    # colour camera 0.1 m to the right: a point at z = 1 appears one column left (fx 10)
    T = np.eye(4)
    T[0, 3] = -0.1
    shifted = colorize(points, color=color, color_intrinsics=INTR, T_color_depth=T, fill=(1, 2, 3))
    inside = cols >= 1
    np.testing.assert_array_equal(shifted[inside, 0], (cols[inside] - 1) * 30)
    assert (shifted[~inside] == (1, 2, 3)).all()


def test_voxel_downsample_one_point_per_voxel():
    rng = np.random.default_rng(1)
    points = rng.uniform(-1, 1, (5000, 3)).astype(np.float32)
    ids = np.arange(5000)
    kept, kept_ids = voxel_downsample(points, 0.25, ids)
    keys = np.floor(kept / 0.25).astype(int)
    assert (
        len(np.unique(keys, axis=0)) == len(kept) == len(np.unique(np.floor(points / 0.25), axis=0))
    )
    np.testing.assert_array_equal(points[kept_ids], kept)
    assert (np.diff(kept_ids) > 0).all()  # input order kept
    with pytest.raises(ValueError):
        voxel_downsample(points, 0.0)


def test_deproject_640x480_is_fast():
    import time

    intr = Intrinsics(640, 480, 390.0, 390.0, 320.0, 240.0)
    depth = np.random.default_rng(2).uniform(0.3, 3.0, (480, 640)).astype(np.float32)
    deproject(depth, intr)
    t0 = time.perf_counter()
    for _ in range(5):
        points, _ = deproject(depth, intr)
    per_frame = (time.perf_counter() - t0) / 5
    assert len(points) == 640 * 480
    assert per_frame < 0.1  # vectorised: ~10 ms here; a per-pixel loop takes seconds


@pytest.mark.parametrize(("height", "width"), [(480, 640), (4400, 7700)])
def test_color_pixels_match_the_plain_integer_rule(height: int, width: int) -> None:
    """Each point's colour pixel is floor(fx x / z + cx + 0.5), floor(fy y / z + cy + 0.5)
    as a flat row-major index, 0 where the point is behind the camera, at z = 0 or outside
    the image; the same for an image under 2**24 pixels (computed in float32) and above."""
    from afford_logs.geometry.deproject import color_pixels

    rng = np.random.default_rng(3)
    n = 20_000
    z = rng.uniform(0.2, 3.0, n).astype(np.float32)
    z[:50] = 0.0
    z[50:100] = -1.0
    x = (rng.uniform(-1.2, 1.2, n) * z).astype(np.float32)
    y = (rng.uniform(-0.9, 0.9, n) * z).astype(np.float32)
    k = Intrinsics(width=width, height=height, fx=0.45 * width, fy=0.45 * width,
                   cx=width / 2, cy=height / 2)  # fmt: skip
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.floor(x * (np.float32(1) / z) * np.float32(k.fx) + np.float32(k.cx + 0.5))
        v = np.floor(y * (np.float32(1) / z) * np.float32(k.fy) + np.float32(k.cy + 0.5))
    ok = (z > 1e-6) & (u >= 0) & (u < width) & (v >= 0) & (v < height)
    expected = np.where(ok, v, 0).astype(np.int64) * width + np.where(ok, u, 0).astype(np.int64)
    with np.errstate(all="raise"):  # no warning leaks out of color_pixels
        flat, got_ok = color_pixels(
            x, y, z, color_shape=(height, width), color_intrinsics=k, T_color_depth=None
        )
    np.testing.assert_array_equal(got_ok, ok)
    np.testing.assert_array_equal(flat, expected)
    assert 0.2 < ok.mean() < 0.95  # points inside and outside the image
