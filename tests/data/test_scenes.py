"""Synthetic tabletop recordings: scene layout, rendering, noise, ground truth, every layout.

The renderer's own ray casts are the reference geometry: depth read back from a written
recording (and the points of its converted MCAP) must lie on the scene's surfaces.
"""

from __future__ import annotations

import json
from itertools import combinations
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from afford_logs.convert import convert_recording
from afford_logs.data import placement, scenes, shading
from afford_logs.data.scenes import SceneConfig, build_scene, render_frames, synth_recording
from afford_logs.errors import ConfigError, OutputError
from afford_logs.geometry.deproject import deproject, project
from afford_logs.io.bags import open_recording
from afford_logs.io.pointcloud2 import decode_pointcloud2
from afford_logs.labels import NONE_ID, NUM_CLASSES

SMALL = {"width": 160, "height": 120}


@pytest.fixture(scope="module")
def scene() -> scenes.Scene:
    return build_scene(SceneConfig(frames=12, objects=3, seed=7, noise=False))


@pytest.fixture(scope="module")
def noisy_scene() -> scenes.Scene:
    return build_scene(SceneConfig(frames=2, objects=3, seed=7, noise=True))


def to_world(points_cam: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    return (points_cam @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]).astype(np.float32)


# ---------------------------------------------------------------- scene layout


def test_objects_rest_on_table_without_overlap(scene):
    assert [o.object_id for o in scene.objects] == [1, 2, 3]
    half = np.array(scene.table_size) / 2
    rects = []
    for obj in scene.objects:
        v = obj.shape.vertices @ obj.T_world_object[:3, :3].T + obj.T_world_object[:3, 3]
        assert abs(v[:, 2].min() - scene.table_height) < 1e-9  # standing on the top
        assert np.all(np.abs(v[:, :2]) < half)  # inside the table's edges
        assert 0.01 < obj.shape.extent.max() < 0.7  # real-world size, metres
        yaw = np.arctan2(obj.T_world_object[1, 0], obj.T_world_object[0, 0])
        rects.append(placement.footprint(obj.shape, yaw, obj.T_world_object[:2, 3]))
    for a, b in combinations(rects, 2):
        assert not placement.rects_overlap(a, b, scenes.PLACEMENT_MARGIN_M - 1e-6)


def test_footprint_overlap_test():
    sq = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert placement.rects_overlap(sq, sq + 0.5, 0.0)
    assert not placement.rects_overlap(sq, sq + [1.2, 0.0], 0.1)
    assert placement.rects_overlap(sq, sq + [1.2, 0.0], 0.3)  # closer than the margin
    diamond = (sq - 0.5) @ np.array([[1, -1], [1, 1]]) / np.sqrt(2) + [1.75, 1.75]
    assert not placement.rects_overlap(sq, diamond, 0.0)  # bounding boxes overlap, shapes do not


def test_camera_moves_smoothly_at_working_distance(scene):
    eyes = scene.poses[:, :3, 3]
    centre = np.array([0.0, 0.0, scene.table_height])
    dist = np.linalg.norm(eyes - centre, axis=1)
    assert np.all(dist > 0.4) and np.all(dist < 1.8)
    assert np.all(eyes[:, 2] > scene.table_height + 0.2)  # above the table, looking down
    assert np.all(scene.poses[:, 2, 2] < -0.2)  # optical axis points down
    step = np.linalg.norm(np.diff(eyes, axis=0), axis=1)
    assert step.max() < 0.02 and step.mean() > 1e-4  # moving, < 0.6 m/s at 30 fps
    for R in scene.poses[:, :3, :3]:
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
        assert np.linalg.det(R) > 0


def test_too_many_objects_and_bad_config():
    with pytest.raises(ConfigError, match="objects"):
        build_scene(SceneConfig(objects=0))
    with pytest.raises(ConfigError, match="frames"):
        build_scene(SceneConfig(frames=0))
    with pytest.raises(ConfigError, match="unknown shape categories"):
        build_scene(SceneConfig(categories=("mug", "spaceship")))


# ---------------------------------------------------------------- rendering


def test_render_is_deterministic_by_seed():
    cfg = SceneConfig(frames=2, objects=2, seed=3, **SMALL)
    a, b = list(render_frames(cfg)), list(render_frames(cfg))
    other = next(render_frames(SceneConfig(frames=1, objects=2, seed=4, **SMALL)))
    for fa, fb in zip(a, b, strict=True):
        np.testing.assert_array_equal(fa.depth_m, fb.depth_m)
        np.testing.assert_array_equal(fa.color, fb.color)
        np.testing.assert_array_equal(fa.ground_truth.object_ids, fb.ground_truth.object_ids)
        assert fa.stamp_ns == fb.stamp_ns
    assert not np.array_equal(a[0].depth_m, a[1].depth_m)  # the camera moved
    assert not np.array_equal(a[0].depth_m, other.depth_m)


def test_frame_metadata(scene):
    frames = [scene.render(i).frame for i in (0, 1, 2)]
    f = frames[0]
    assert f.depth_m.shape == (480, 640) and f.depth_m.dtype == np.float32
    assert f.color.shape == (480, 640, 3) and f.color.dtype == np.uint8
    assert f.frame_id == "camera_depth_optical_frame"
    assert f.color_frame_id == "camera_color_optical_frame"
    assert f.depth_scale == 0.001
    assert 380 < f.intrinsics.fx < 400 and abs(f.intrinsics.cx - 320) < 5
    assert 600 < f.color_intrinsics.fx < 625 and abs(f.color_intrinsics.cy - 240) < 5
    T = f.T_color_depth
    assert abs(np.linalg.norm(T[:3, 3]) - 0.015) < 0.002 and abs(T[0, 3]) > 0.01
    assert np.degrees(np.arccos((np.trace(T[:3, :3]) - 1) / 2)) < 0.5  # tiny rotation
    assert [x.log_time_ns for x in frames] == [0, 33_333_333, 66_666_667]
    periods = np.diff([x.stamp_ns for x in frames])
    assert np.all(np.abs(periods - 33_333_333) < 5_000)
    assert f.stamp_ns > 10**18  # device global time, not the log clock
    assert [x.index for x in frames] == [0, 1, 2]


def test_noise_free_depth_deprojects_onto_hit_points(scene):
    for i in (0, 5):
        r = scene.render(i)
        np.testing.assert_array_equal(r.frame.depth_m, r.depth_clean_m)
        points, index = deproject(r.frame.depth_m, r.frame.intrinsics)
        hits = scene.hit_points_world(i)
        assert len(index) == np.isfinite(hits[:, 0]).sum() > 0.9 * hits.shape[0]
        err = np.linalg.norm(to_world(points, r.T_world_depth) - hits[index], axis=1)
        assert err.max() < 1e-4
        # ... and those points lie on the scene's surfaces
        assert scene.surface_distance(hits[index]).max() < 1e-4


def test_ground_truth_consistent(scene):
    f = scene.render(0).frame
    obj, aff = f.ground_truth.object_ids, f.ground_truth.affordance_ids
    assert obj.shape == aff.shape == f.depth_m.shape
    assert obj.dtype == np.uint16 and aff.dtype == np.uint8
    counts = np.bincount(obj.ravel(), minlength=4)
    assert len(counts) == 4 and np.all(counts[1:] > 100)  # every object visible in frame 0
    assert np.all(aff < NUM_CLASSES)
    assert np.all(aff[obj == 0] == NONE_ID)  # table, floor, walls
    for o in scene.objects:
        labels = set(np.unique(aff[obj == o.object_id]).tolist())
        assert labels <= set(o.shape.part_affordance)
        assert labels - {NONE_ID}  # some labelled part is seen
    # object pixels are nearer than the table behind them: they stand on it
    points, index = deproject(f.depth_m, f.intrinsics)
    z_world = to_world(points, scene.poses[0])[:, 2]
    on_obj = obj.ravel()[index] > 0
    assert np.all(z_world[on_obj] > scene.table_height - 1e-3)


def test_color_aligned_with_depth_through_extrinsics(scene):
    f = scene.render(3).frame
    points, index = deproject(f.depth_m, f.intrinsics)
    pc = points @ f.T_color_depth[:3, :3].T + f.T_color_depth[:3, 3]
    u, v, ok = project(pc, f.color_intrinsics)
    seen = scene.color_object_ids(3)[v[ok], u[ok]]
    truth = f.ground_truth.object_ids.ravel()[index[ok]]
    fg = truth > 0
    assert fg.sum() > 500 and (seen[fg] == truth[fg]).mean() > 0.97
    # without the extrinsics (depth taken as the colour frame) alignment is visibly worse
    u0, v0, ok0 = project(points, f.color_intrinsics)
    seen0 = scene.color_object_ids(3)[v0[ok0], u0[ok0]]
    truth0 = f.ground_truth.object_ids.ravel()[index[ok0]]
    assert (seen0[truth0 > 0] == truth0[truth0 > 0]).mean() < (seen[fg] == truth[fg]).mean()
    # shading: objects are lit differently from the wooden table
    assert f.color.reshape(-1, 3).std(axis=0).min() > 10


def test_noise_model(scene, noisy_scene):
    r = noisy_scene.render(0)
    clean, noisy = r.depth_clean_m, r.frame.depth_m
    both = (clean > 0) & (noisy > 0)
    holes = (clean > 0) & (noisy == 0)
    assert 0.003 < holes.mean() < 0.15  # holes at edges, shadows, dropouts
    np.testing.assert_allclose(noisy[noisy > 0] * 1000, np.rint(noisy[noisy > 0] * 1000), atol=1e-3)
    err, z = (noisy - clean)[both], clean[both]
    assert np.all(np.abs(err) < 6 * scenes.NOISE_K_PER_M * z**2 + 0.001)  # no outliers
    for lo, hi in ((0.5, 1.0), (1.5, 3.0)):
        sel = (z > lo) & (z < hi)
        k = np.std(err[sel]) / np.mean(z[sel] ** 2)  # sigma = k z^2, plus quantisation
        assert 0.7 * scenes.NOISE_K_PER_M < k < 1.6 * scenes.NOISE_K_PER_M
    # the right imager's shadow: a band of holes left of each object, as wide as the disparity
    # step fx B (1/z_fg - 1/z_bg); right of objects only the pixel next to the jump may drop
    obj = clean_object_mask(noisy_scene, 0)
    fb = noisy_scene.depth_intrinsics.fx * scenes.STEREO_BASELINE_M
    v, u = np.nonzero(obj[:, 1:] & ~obj[:, :-1])  # background at u, object at u + 1
    band = fb * (1 / clean[v, u + 1] - 1 / clean[v, u])
    sel = (band >= 3) & (u >= 1) & ~obj[v, np.maximum(u - 1, 0)]
    assert sel.sum() > 20 and holes[v[sel], u[sel] - 1].mean() > 0.9
    v, u = np.nonzero(obj[:, :-1] & ~obj[:, 1:])  # object at u, background at u + 1
    band = fb * (1 / clean[v, u] - 1 / clean[v, u + 1])
    u2 = np.minimum(u + 2, obj.shape[1] - 1)
    # u + 2 must lie inside a smooth background patch: no jump to its right, above or below
    # (a slanted object edge one row away is a discontinuity of its own)
    vu, vd = np.maximum(v - 1, 0), np.minimum(v + 1, obj.shape[0] - 1)
    u3 = np.minimum(u + 3, obj.shape[1] - 1)
    ref = clean[v, u2]
    smooth = np.ones_like(ref, dtype=bool)
    for nb in (clean[v, u + 1], clean[v, u3], clean[vu, u2], clean[vd, u2]):
        smooth &= np.abs(nb - ref) < 0.02 * ref
    sel = (band >= 3) & (u + 2 < obj.shape[1]) & ~obj[v, u2] & smooth
    assert sel.sum() > 20 and holes[v[sel], u[sel] + 2].mean() < 0.1
    # the ground truth describes the valid pixels only
    assert np.all(r.frame.ground_truth.object_ids[noisy == 0] == 0)


def clean_object_mask(scene: scenes.Scene, index: int) -> np.ndarray:
    clean_scene = build_scene(SceneConfig(frames=scene.cfg.frames, objects=3, seed=7, noise=False))
    return clean_scene.render(index).frame.ground_truth.object_ids > 0


# ---------------------------------------------------------------- recordings, every layout

LAYOUTS = [
    ("realsense-ros1", "rec.bag", SMALL),
    ("realsense-ros2", "rec.db3", SMALL),
    ("realsense-ros2", "rec.mcap", {"width": 640, "height": 480}),
    ("realsense-ros2", "rec", SMALL),  # a rosbag2 folder
    ("sdk-bag", "rec.bag", SMALL),
    ("sdk-bag-249", "rec.bag", SMALL),
    ("sdk-db3", "rec.db3", SMALL),
]


@pytest.mark.parametrize(("layout", "name", "size"), LAYOUTS)
def test_recording_reads_back_on_the_geometry(tmp_path, layout, name, size):
    src = tmp_path / name
    summary = synth_recording(
        src, layout=layout, frames=2, objects=3, seed=11, noise=False, progress=False, **size
    )
    assert summary["layout"] == layout and summary["frames"] == 2 and len(summary["objects"]) == 3
    json.dumps(summary)
    ref = build_scene(SceneConfig(frames=2, objects=3, seed=11, noise=False, **size))
    expected = ref.render(0).frame
    with open_recording(src) as rec:
        assert rec.layout == layout
        frames = list(rec.depth_frames())
    assert len(frames) == 2
    f = frames[0]
    assert f.depth_m.shape == (size["height"], size["width"])
    assert f.log_time_ns == 0 and f.stamp_ns == expected.stamp_ns
    points, index = deproject(f.depth_m, f.intrinsics)
    assert len(points) > 0.9 * f.depth_m.size
    dist = ref.surface_distance(to_world(points, ref.poses[0]))
    assert dist.mean() < 0.01 and dist.mean() < 0.001  # mm quantisation only
    np.testing.assert_array_equal(f.ground_truth.object_ids, expected.ground_truth.object_ids)
    np.testing.assert_array_equal(
        f.ground_truth.affordance_ids, expected.ground_truth.affordance_ids
    )
    np.testing.assert_array_equal(f.color, expected.color)
    np.testing.assert_allclose(f.T_color_depth, expected.T_color_depth, atol=1e-6)
    # converted to MCAP: the first cloud lies on the ground-truth geometry too
    dst = tmp_path / "out.mcap"
    convert_recording(src=src, dst=dst, progress=False)
    cloud = first_pointcloud(dst)
    dist = ref.surface_distance(to_world(cloud, ref.poses[0]))
    assert len(cloud) == len(points) and dist.mean() < 0.01


def first_pointcloud(path: Path) -> np.ndarray:
    from mcap.reader import make_reader

    with path.open("rb") as fh:
        for schema, _, message in make_reader(fh).iter_messages():
            if schema is not None and schema.name == "sensor_msgs/msg/PointCloud2":
                arr, _, _ = decode_pointcloud2(message.data)
                return np.stack([arr["x"], arr["y"], arr["z"]], axis=1)
    raise AssertionError(f"no PointCloud2 in {path.name}")


def test_noisy_recording_stays_within_a_centimetre(tmp_path):
    src = tmp_path / "noisy.mcap"
    synth_recording(src, layout="realsense-ros2", frames=1, objects=2, seed=5, progress=False)
    ref = build_scene(SceneConfig(frames=1, objects=2, seed=5))
    with open_recording(src) as rec:
        f = next(iter(rec.depth_frames()))
    points, _ = deproject(f.depth_m, f.intrinsics)
    near = points[:, 2] < 2.0
    dist = ref.surface_distance(to_world(points[near], ref.poses[0]))
    assert 0.0005 < dist.mean() < 0.01


def test_synth_recording_refuses_bad_requests(tmp_path):
    with pytest.raises(ConfigError, match="unknown layout 'kinect'"):
        synth_recording(tmp_path / "x.bag", layout="kinect", frames=1, objects=1, seed=0)
    with pytest.raises(OutputError, match="cannot be written"):
        synth_recording(tmp_path / "x.mcap", layout="sdk-bag", frames=1, objects=1, seed=0, **SMALL)
    existing = tmp_path / "old.bag"
    existing.write_bytes(b"keep me")
    with pytest.raises(OutputError, match="exists"):
        synth_recording(existing, layout="sdk-bag", frames=1, objects=1, seed=0, **SMALL)
    assert existing.read_bytes() == b"keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.bag"]  # nothing half-written


def test_cli_synth_recording(tmp_path):
    from afford_logs.cli.main import main

    out = tmp_path / "cli.bag"
    args = ["synth", "recording", str(out), "--layout", "sdk-bag-249", "--frames", "2"]
    args += ["--objects", "2", "--seed", "1"]
    result = CliRunner().invoke(main, [*args, "--no-noise", "--size", "160x120"])
    assert result.exit_code == 0, result.output
    assert "cli.bag" in result.output and "2 frames" in result.output
    with open_recording(out) as rec:
        assert rec.layout == "sdk-bag-249" and len(list(rec.depth_frames())) == 2
    again = CliRunner().invoke(main, args)
    assert again.exit_code == 1 and "exists" in again.output and "Traceback" not in again.output


def test_upsample2_is_bilinear_with_aligned_centres():
    rng = np.random.default_rng(0)
    img = rng.random((5, 7, 3)).astype(np.float32)
    h, w = img.shape[:2]
    ys = np.clip(np.arange(2 * h) / 2 - 0.25, 0, h - 1)  # full-res pixel u sits at u/2 - 1/4
    xs = np.clip(np.arange(2 * w) / 2 - 0.25, 0, w - 1)
    y0, x0 = np.floor(ys).astype(int), np.floor(xs).astype(int)
    y1, x1 = np.minimum(y0 + 1, h - 1), np.minimum(x0 + 1, w - 1)
    fy, fx = (ys - y0)[:, None, None], (xs - x0)[None, :, None]
    expected = (
        img[y0][:, x0] * (1 - fy) * (1 - fx)
        + img[y1][:, x0] * fy * (1 - fx)
        + img[y0][:, x1] * (1 - fy) * fx
        + img[y1][:, x1] * fy * fx
    )
    np.testing.assert_allclose(shading.upsample2(img), expected, atol=1e-6)


def test_cli_synth_recording_bad_options(tmp_path):
    from afford_logs.cli.main import main

    out = str(tmp_path / "x.bag")
    bad_size = CliRunner().invoke(main, ["synth", "recording", out, "--size", "640"])
    assert bad_size.exit_code == 2 and "WIDTHxHEIGHT" in bad_size.output
    bad_layout = CliRunner().invoke(main, ["synth", "recording", out, "--layout", "kinect"])
    assert bad_layout.exit_code == 2 and "realsense-ros1" in bad_layout.output
    assert not list(tmp_path.iterdir())


def test_stereo_shadow_width_matches_disparity_step():
    from afford_logs.data.sensor import STEREO_BASELINE_M, apply_depth_noise

    h, w, fx = 40, 200, 390.0
    clean = np.full((h, w), 2.0, np.float32)  # a wall at 2 m
    clean[:, 100:140] = 0.8  # a board at 0.8 m, columns 100-139
    noisy = apply_depth_noise(
        clean, cos_incidence=np.ones((h, w), np.float32), fx=fx, rng=np.random.default_rng(1)
    )
    band = fx * STEREO_BASELINE_M * (1 / 0.8 - 1 / 2.0)  # 14.6 px
    shadow = (noisy[:, :100] == 0).mean(axis=0)  # per column, left of the board
    assert np.all(shadow[100 - int(band) : 99] == 1.0)  # the whole band, every row
    assert shadow[: 100 - int(band) - 2].mean() < 0.01  # beyond it: random dropouts only
    assert (noisy[:, 141:] == 0).mean() < 0.01  # right of the board: no shadow
    assert (noisy[:, 140] == 0).mean() > 0.3  # the pixel next to the jump often drops
