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


def _azimuth_from_front_deg(shape, T: np.ndarray) -> float:
    """Angle (degrees) between the camera's horizontal direction and the shape's front (-y)."""
    center = (shape.vertices.min(axis=0) + shape.vertices.max(axis=0)) / 2
    d = T[:3, 3] - center
    return float(np.degrees(np.arctan2(abs(d[0]), -d[1])))  # 0: in front, 180: behind


def test_front_facing_objects_are_seen_from_the_front_unless_any_side() -> None:
    """A monitor's views stay within 75 degrees of its screen by default; with any_side they
    go all round, the back included; a mug is seen from every side either way."""
    display = make_shape("display", np.random.default_rng(0))
    rng = np.random.default_rng(1)
    front = [_azimuth_from_front_deg(display, robot_camera(display, rng)) for _ in range(300)]
    assert max(front) <= 75.0 + 1e-6
    rng = np.random.default_rng(1)
    every = [
        _azimuth_from_front_deg(display, robot_camera(display, rng, any_side=True))
        for _ in range(300)
    ]
    assert max(every) > 170.0 and np.mean(np.array(every) > 90.0) > 0.35
    mug = make_shape("mug", np.random.default_rng(0))
    for any_side in (False, True):
        rng = np.random.default_rng(2)
        cams = [robot_camera(mug, rng, any_side=any_side) for _ in range(50)]
        assert max(_azimuth_from_front_deg(mug, T) for T in cams) > 150.0
    rng_a, rng_b = np.random.default_rng(3), np.random.default_rng(3)
    np.testing.assert_array_equal(  # the same draws: only the front-facing categories change
        robot_camera(mug, rng_a), robot_camera(mug, rng_b, any_side=True)
    )


def test_the_back_of_a_monitor_is_none() -> None:
    """Views from behind (any_side) see the housing and stand, labelled none: what a model
    trained on front views alone calls display."""
    from afford_logs.labels import AFFORDANCES

    none = AFFORDANCES.index("none")
    display = make_shape("display", np.random.default_rng(4))
    rng = np.random.default_rng(5)
    shares = []
    for _ in range(40):
        T = robot_camera(display, rng, any_side=True)
        if _azimuth_from_front_deg(display, T) > 120.0:
            _, labels = render_view(display, T, rng=rng)
            shares.append(np.mean(labels == none))
    assert len(shares) >= 5 and min(shares) > 0.95


def test_back_views_script_draws_the_side_it_names() -> None:
    """docs/results/back_views.py: its front views of a monitor see the screen, its back views
    see none of it, and the module's view direction is put back afterwards."""
    import runpy
    from pathlib import Path

    import afford_logs.data.views as views
    from afford_logs.labels import AFFORDANCES

    script = Path(__file__).resolve().parents[2] / "docs" / "results" / "back_views.py"
    side_views = runpy.run_path(str(script))["_side_views"]
    before = views.view_direction
    display = AFFORDANCES.index("display")
    front, back = side_views("front", 2)["display"], side_views("back", 2)["display"]
    assert views.view_direction is before
    assert all(np.mean(v["label"] == display) > 0.2 for v in front)
    assert all(np.mean(v["label"] == display) < 0.02 for v in back)
