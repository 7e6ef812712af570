"""The cropper: ObjectCrop fields, FPS sample rows, mapping back, a frame's crops."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from afford_logs.geometry.crops import FrameCropper, crop_object, map_to_points
from afford_logs.geometry.normalize import normalize_points
from afford_logs.geometry.sample import NUM_POINTS, farthest_point_sample


def _cloud(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return (rng.normal(size=(n, 3)) * [0.1, 0.05, 0.2] + [0.3, -0.1, 1.2]).astype(np.float32)


def test_crop_fields_and_normalisation_round_trip() -> None:
    cloud = _cloud(30_000)
    rows = np.flatnonzero(cloud[:, 0] > 0.3)  # one "object" of the cloud
    crop = crop_object(cloud, rows=rows, object_id=7)
    assert crop.id == 7 and (crop.rows == rows).all()
    assert crop.points.shape == (len(rows), 3) and (crop.points == cloud[rows]).all()
    assert crop.sample.shape == (NUM_POINTS,) and crop.sample.dtype == np.int64
    assert crop.normalised.shape == (NUM_POINTS, 3) and crop.normalised.dtype == np.float32
    # centroid and scale undo the training normalisation of the sampled points
    sampled = crop.points[crop.sample]
    np.testing.assert_allclose(crop.normalised * crop.scale + crop.centroid, sampled, atol=1e-5)
    np.testing.assert_allclose(crop.normalised.mean(axis=0), 0.0, atol=1e-5)
    assert np.isclose(np.linalg.norm(crop.normalised, axis=1).max(), 1.0, atol=1e-5)
    want, centroid, scale = normalize_points(sampled)
    np.testing.assert_array_equal(crop.normalised, want)
    assert crop.scale == scale and (crop.centroid == centroid).all()
    # the sample is the FPS sample of the object's points, distinct rows
    assert (crop.sample == farthest_point_sample(crop.points, NUM_POINTS)).all()
    assert crop.sample_count == NUM_POINTS == len(np.unique(crop.sample))
    # no rows: the whole cloud is the object
    whole = crop_object(cloud[:5000])
    assert whole.id == 0 and (whole.rows == np.arange(5000)).all()


def test_small_object_with_repeated_points_is_sampled_permutation_safe() -> None:
    """Fewer points than the sample, and fewer distinct points than the FPS prefix."""
    rng = np.random.default_rng(1)
    distinct = _cloud(40, seed=2)
    cloud = distinct[rng.integers(0, 40, 900)]  # 900 rows, 40 distinct positions
    crop = crop_object(cloud)
    assert crop.sample.shape == (NUM_POINTS,)
    # every row once, in FPS order, before the padding repeats them
    assert sorted(crop.sample[:900].tolist()) == list(range(900))
    assert crop.sample_count == 900
    assert np.isfinite(crop.normalised).all()
    with pytest.raises(ValueError):
        crop_object(np.zeros((0, 3), np.float32))


def test_map_back_gives_every_point_the_value_of_its_nearest_sample() -> None:
    cloud = _cloud(20_000, seed=3)
    crop = crop_object(cloud, num_points=256)
    values = np.arange(256)
    labels = map_to_points(crop, values)
    assert labels.shape == (20_000,)  # every point gets a label
    assert (labels[crop.sample] == values).all()  # sampled points keep their own
    sub = crop.points[:400]
    brute = np.linalg.norm(sub[:, None] - crop.points[crop.sample][None], axis=2).argmin(axis=1)
    assert (labels[:400] == brute).all()
    scores = np.random.default_rng(4).random((256, 5)).astype(np.float32)
    assert map_to_points(crop, scores).shape == (20_000, 5)
    with pytest.raises(ValueError, match="rows"):
        map_to_points(crop, values[:10])


def test_frame_cropper_crops_the_objects_of_a_frame_and_tracks_them() -> None:
    from afford_logs.data.scenes import SceneConfig, render_frames

    frames = list(render_frames(SceneConfig(frames=2, objects=2, seed=4, width=320, height=240)))
    cropper = FrameCropper()
    timings: dict[str, float] = {}
    points, pixel_index, crops = cropper.crops(frames[0], timings)
    assert set(timings) == {"deproject", "localize", "sample"}
    assert len(points) == len(pixel_index) and len(crops) == 2
    assert [c.id for c in crops] == [1, 2]
    for crop in crops:
        assert (crop.points == points[crop.rows]).all()
        gt = frames[0].ground_truth.object_ids.reshape(-1)[pixel_index[crop.rows]]
        assert (gt == np.bincount(gt).argmax()).mean() > 0.9  # one object each
    again = cropper.crops(frames[1])[2]
    assert sorted(c.id for c in again) == [1, 2]  # the same objects keep their ids


def test_frame_cropper_without_map_back_gives_the_same_samples_and_no_nearest() -> None:
    """export and the scan dataset keep the samples only: no nearest sample per point."""
    from afford_logs.data.scenes import SceneConfig, render_frames

    frame = next(
        iter(render_frames(SceneConfig(frames=1, objects=2, seed=5, width=320, height=240)))
    )
    full = FrameCropper().crops(frame)[2]
    bare = FrameCropper(map_back=False).crops(frame)[2]
    assert len(full) == len(bare) == 2
    for a, b in zip(full, bare, strict=True):
        assert a.nearest is not None and b.nearest is None
        assert (a.rows == b.rows).all() and (a.sample == b.sample).all()
        assert (a.normalised == b.normalised).all()
        values = np.arange(len(a.sample))
        assert (map_to_points(b, values) == map_to_points(a, values)).all()  # computed then


def _heavy_modules_after(run: str) -> tuple[str, str]:
    """Run ``run`` (Python statements) in a fresh interpreter; return what it loaded of
    open3d and scipy, and of torch.compile's dynamo, a text model, rerun and ray."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        f"{run}\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('open3d', 'scipy')))\n"
        "print([m for m in ('torch._dynamo', 'transformers', 'rerun', 'ray') if m in sys.modules])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    heavy, imported = out.stdout.strip().splitlines()[-2:]
    return heavy, imported


def test_export_loads_neither_open3d_nor_scipy(
    tmp_path: Path, synth_bag: Callable[..., Path]
) -> None:
    """The image localizer and a cropper without map back need no open3d (0.7 s to import)
    and no scipy (0.4 s)."""
    bag = synth_bag("noo3d", frames=2, objects=2, seed=6, width=256, height=192)
    heavy, imported = _heavy_modules_after(
        "from afford_logs.export import export_recording\n"
        f"export_recording(src={str(bag)!r}, out_dir={str(tmp_path / 'out')!r}, progress=False)"
    )
    assert heavy == "[]"
    # nor torch.compile's dynamo (1.4 s), a text model for cached labels, rerun or ray
    assert imported == "[]"


def test_infer_loads_neither_open3d_nor_scipy(
    tmp_path: Path, synth_bag: Callable[..., Path]
) -> None:
    """infer's KD-trees are pykdtree's and its components numpy's: an infer run (and every
    batch worker) spares open3d's 0.7 s import and scipy's 0.4 s, and loads nothing heavy
    that it does not run."""
    bag = synth_bag("noo3d_infer", frames=2, objects=2, seed=6, width=256, height=192)
    heavy, imported = _heavy_modules_after(
        "from afford_logs.infer import infer_recording\n"
        f"infer_recording(src={str(bag)!r}, dst={str(tmp_path / 'o.mcap')!r}, labels='grasp',"
        " progress=False)"
    )
    assert heavy == "[]"
    assert imported == "[]"


def test_locate_then_sample_is_crops_and_sample_keeps_no_state() -> None:
    """infer runs the two halves on two pipeline threads: sampling a frame located earlier,
    after the tracker has moved on, gives that frame's crops all the same."""
    from afford_logs.data.scenes import SceneConfig, render_frames

    frames = list(render_frames(SceneConfig(frames=2, objects=2, seed=4, width=320, height=240)))
    whole = FrameCropper()
    want = [whole.crops(f)[2] for f in frames]
    halves = FrameCropper()
    timings: dict[str, float] = {}
    located = [halves.locate(f, timings if i == 0 else None) for i, f in enumerate(frames)]
    assert set(timings) == {"deproject", "localize"}
    assert located[0].pixel_index.shape == (len(located[0].points),)
    got = [halves.sample(loc, timings) for loc in reversed(located)][::-1]
    assert "sample" in timings
    for a_frame, b_frame in zip(want, got, strict=True):
        assert [c.id for c in a_frame] == [c.id for c in b_frame] == [1, 2]
        for a, b in zip(a_frame, b_frame, strict=True):
            assert (a.rows == b.rows).all() and (a.sample == b.sample).all()
            assert (a.normalised == b.normalised).all() and (a.nearest == b.nearest).all()
            assert (a.R_cam_object == b.R_cam_object).all() and a.up_source == b.up_source
