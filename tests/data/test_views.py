"""Partial views as a D435 on a robot sees them: distance, noise along the ray, holes, labels."""

from __future__ import annotations

import numpy as np
import pytest

from afford_logs.data.sensor import DEPTH_INTRINSICS_640, NOISE_K_PER_M
from afford_logs.data.shapes import make_shape
from afford_logs.data.views import DISTANCE_M, FIT_RADII, render_view, robot_camera, sensor_partial


def _distance(shape, T: np.ndarray) -> float:
    center = (shape.vertices.min(axis=0) + shape.vertices.max(axis=0)) / 2
    return float(np.linalg.norm(T[:3, 3] - center))


@pytest.mark.parametrize("category", ["mug", "chair"])
def test_camera_distance_is_a_robots_and_fits_the_object(category: str) -> None:
    rng = np.random.default_rng(0)
    shape = make_shape(category, rng)
    radius = float(np.linalg.norm(shape.extent)) / 2
    near = max(DISTANCE_M[0], FIT_RADII * radius)
    far = max(DISTANCE_M[1], near + 0.5)
    dists = [_distance(shape, robot_camera(shape, rng)) for _ in range(200)]
    assert near - 1e-9 <= min(dists) and max(dists) <= far + 1e-9
    assert max(dists) - min(dists) > 0.7 * (far - near)  # spread over the range
    if category == "mug":
        assert min(dists) < 0.5 and max(dists) > 1.4  # 0.4-1.5 m for a small object


def test_sensor_noise_grows_with_depth_along_the_ray_and_leaves_holes() -> None:
    """The same view with and without the D435 model: the noisy points lie on the clean
    points' rays, their depth error is about k z^2, and some pixels are lost."""
    from afford_logs.data.camera_path import look_at

    shape = make_shape("bowl", np.random.default_rng(1))
    center = (shape.vertices.min(axis=0) + shape.vertices.max(axis=0)) / 2
    for distance in (0.5, 1.4):
        T = look_at(center + distance * np.array([0.0, -0.8, 0.6]), center, 0.0)
        clean, _ = render_view(shape, T, rng=np.random.default_rng(2), noise=False)
        noisy, labels = render_view(shape, T, rng=np.random.default_rng(2), noise=True)
        assert 0.5 * len(clean) < len(noisy) < len(clean)  # holes and dropouts
        assert len(labels) == len(noisy)
        # each point projected back into the image: on its pixel's ray, so on a pixel centre
        pixels = {}
        for name, pts in (("clean", clean), ("noisy", noisy)):
            cam = (pts - T[:3, 3]) @ T[:3, :3]  # camera frame
            uv = cam[:, :2] / cam[:, 2:] * DEPTH_INTRINSICS_640.fx
            pixels[name] = (np.round(uv * 1000).astype(np.int64), cam[:, 2])
        index = {tuple(k): i for i, k in enumerate(pixels["clean"][0])}
        pairs = [
            (index[tuple(k)], j) for j, k in enumerate(pixels["noisy"][0]) if tuple(k) in index
        ]
        assert len(pairs) == len(noisy)  # every noisy point is on a clean point's ray
        z_clean, z_noisy = pixels["clean"][1], pixels["noisy"][1]
        ci, ni = np.array(pairs).T
        err = z_noisy[ni] - z_clean[ci]
        sigma = NOISE_K_PER_M * distance**2
        assert 0.6 * sigma < float(np.std(err)) < 1.6 * sigma + 0.0005  # + 1 mm quantisation


def test_sensor_partial_is_normalised_labelled_and_repeatable() -> None:
    shape = make_shape("mug", np.random.default_rng(3))
    a = sensor_partial(shape, n=512, rng=np.random.default_rng(4))
    b = sensor_partial(shape, n=512, rng=np.random.default_rng(4))
    assert a["coordinate"].shape == (512, 3) and a["coordinate"].dtype == np.float32
    np.testing.assert_allclose(a["coordinate"].mean(axis=0), 0.0, atol=1e-5)
    assert np.linalg.norm(a["coordinate"], axis=1).max() == pytest.approx(1.0, abs=1e-5)
    assert set(np.unique(a["label"])) <= set(shape.part_affordance)
    assert len(np.unique(a["label"])) >= 2
    np.testing.assert_array_equal(a["coordinate"], b["coordinate"])
    # z up: the mug stands on its base, the sample is taller than it is deep from the camera
    assert a["coordinate"][:, 2].max() - a["coordinate"][:, 2].min() > 0.8
