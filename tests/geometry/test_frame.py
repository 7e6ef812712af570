"""The object frame: the rotation, where "up" comes from, and the acceptance tests of issue 11."""

from __future__ import annotations

import numpy as np
import pytest

from afford_logs.geometry.crops import FrameCropper, crop_object
from afford_logs.geometry.frame import (
    CAMERA_UP,
    frame_up,
    object_rotation,
    tilt_deg,
    unit_vector,
)
from afford_logs.geometry.localize import Localization
from afford_logs.types import UpSource


def _rot(axis: str, deg: float) -> np.ndarray:
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


@pytest.mark.parametrize("pitch", [0.0, 30.0, 70.0, 89.5, 90.0])
def test_object_rotation_is_right_handed_z_up_x_along_the_view(pitch: float) -> None:
    """A camera pitched down: z is up, x the view direction made horizontal, y = z x x."""
    up = _rot("x", pitch) @ CAMERA_UP  # world up seen from a camera looking down by `pitch`
    R = object_rotation(up=up)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], up, atol=1e-12)
    # x is horizontal and points where the camera looks (or, looking straight down, where the
    # image's top is): positive along the optical axis or the image's up
    assert abs(R[:, 0] @ up) < 1e-12
    assert R[:, 0] @ np.array([0.0, 0.0, 1.0]) + R[:, 0] @ CAMERA_UP > 0.9
    assert R[2, 0] >= 0.0 and R[0, 0] == pytest.approx(0.0, abs=1e-9)


def test_frame_up_prefers_the_support_then_the_accelerometer_then_the_camera() -> None:
    normal = unit_vector([0.1, -0.9, -0.3])
    accel = np.array([0.0, -5.0, -8.0])
    with_plane = Localization(objects=(), support_normal=normal, support_offset=0.5)
    up, source = frame_up(with_plane, accel_mps2=accel)
    assert source is UpSource.SUPPORT_PLANE and np.allclose(up, normal)
    up, source = frame_up(Localization(objects=()), accel_mps2=accel)
    assert source is UpSource.ACCELEROMETER and np.allclose(up, accel / np.linalg.norm(accel))
    for weak in (None, [0.0, 0.0, 0.5], [np.nan, 1.0, 1.0]):
        up, source = frame_up(Localization(objects=()), accel_mps2=weak)
        assert source is UpSource.CAMERA and np.allclose(up, CAMERA_UP)
    assert source == "camera"  # a StrEnum: written as its value


def test_crop_in_the_object_frame_undoes_to_the_camera_points() -> None:
    rng = np.random.default_rng(0)
    cloud = (rng.normal(size=(5000, 3)) * [0.05, 0.1, 0.03] + [0.2, 0.1, 0.9]).astype(np.float32)
    R = object_rotation(up=unit_vector([0.2, -0.8, -0.4]))
    crop = crop_object(cloud, rotation=R, up_source=UpSource.SUPPORT_PLANE)
    assert crop.up_source is UpSource.SUPPORT_PLANE and np.allclose(crop.R_cam_object, R)
    back = crop.centroid + crop.scale * crop.normalised.astype(np.float64) @ R.T
    np.testing.assert_allclose(back, cloud[crop.sample], atol=1e-5)
    np.testing.assert_allclose(crop.normalised.mean(axis=0), 0.0, atol=1e-5)
    assert np.linalg.norm(crop.normalised, axis=1).max() == pytest.approx(1.0, abs=1e-5)
    # the same sample as without a rotation: only the frame changes
    plain = crop_object(cloud)
    assert (plain.sample == crop.sample).all() and np.allclose(plain.R_cam_object, np.eye(3))


def _box_on_tilted_plane(rng: np.random.Generator, tilt: float) -> tuple[np.ndarray, np.ndarray]:
    """A camera 40 degrees down on a table whose plane is rolled by ``tilt`` degrees, and a
    10 x 10 x 15 cm box standing on it. Returns (points (N, 3) camera frame, plane normal)."""
    R_world = _rot("z", tilt) @ _rot("x", 40.0)  # table frame (y down, like the camera) -> camera
    n = 30_000
    table = np.c_[rng.uniform(-0.7, 0.7, n), np.zeros(n), rng.uniform(-0.6, 0.6, n)]
    faces = []
    for axis in (0, 2):
        for side in (-0.05, 0.05):
            f = rng.uniform(-0.05, 0.05, (2000, 3))
            f[:, axis] = side
            f[:, 1] = rng.uniform(-0.15, 0.0, 2000)  # y is down in the table frame: box above
            faces.append(f)
    top = rng.uniform(-0.05, 0.05, (2000, 3))
    top[:, 1] = -0.15
    pts = np.vstack([table, *faces, top])
    pts += rng.normal(0.0, 0.001, pts.shape)
    cam = pts @ R_world.T + [0.0, 0.0, 1.0]  # the table centre 1 m in front of the camera
    return cam.astype(np.float32), R_world @ CAMERA_UP


def test_box_on_a_plane_tilted_20_degrees_gets_z_along_the_plane_normal() -> None:
    """Acceptance (issue 11): the crop's z is within 2 degrees of the support's normal."""
    pts, normal = _box_on_tilted_plane(np.random.default_rng(1), tilt=20.0)
    cropper = FrameCropper()
    crops = cropper.crop_points(pts)
    assert len(crops) == 1 and abs(len(crops[0].rows) - 10_000) < 1000
    crop = crops[0]
    assert crop.up_source is UpSource.SUPPORT_PLANE and cropper.last_up_source == "support_plane"
    assert tilt_deg(crop.R_cam_object[:, 2], normal) < 2.0
    assert tilt_deg(CAMERA_UP, normal) > 40.0  # the camera's -y would have been far off
    # z is the box's height: the points span 0..15 cm above its base in the object frame
    z = crop.normalised[:, 2] * crop.scale
    assert z.max() - z.min() == pytest.approx(0.15, abs=0.01)


def test_no_support_takes_up_from_the_accelerometer() -> None:
    """A box in front of a wall, no floor in view: the accelerometer's up, else the camera's."""
    rng = np.random.default_rng(2)
    pts, normal = _box_on_tilted_plane(rng, tilt=20.0)
    n = 40_000  # the wall: 1.6 m away, facing the camera
    wall = np.c_[rng.uniform(-1.2, 1.2, n), rng.uniform(-1.0, 1.0, n), np.full(n, 1.6)]
    box = np.vstack([pts[30_000:], wall]).astype(np.float32)
    crops = FrameCropper().crop_points(box, accel_mps2=9.81 * normal)
    assert len(crops) == 1 and crops[0].up_source is UpSource.ACCELEROMETER
    assert tilt_deg(crops[0].R_cam_object[:, 2], normal) < 0.01
    crops = FrameCropper().crop_points(box)
    assert crops[0].up_source is UpSource.CAMERA
    np.testing.assert_allclose(crops[0].R_cam_object[:, 2], CAMERA_UP)


def test_one_object_seen_from_20_45_and_70_degrees_gives_the_same_heights() -> None:
    """Acceptance (issue 11): crops of one rendered bottle from camera elevations 20, 45 and
    70 degrees have the same height (z) histograms: the same occupied 1 cm bins and the same
    top; in the camera frame (-y as height) they do not."""
    from afford_logs.data.camera_path import look_at
    from afford_logs.data.scenes import SceneConfig, build_scene

    scene = build_scene(
        SceneConfig(frames=3, objects=1, seed=2, categories=("bottle",), width=320, height=240)
    )
    obj = scene.objects[0]
    height = float(obj.shape.extent[2])
    target = obj.T_world_object[:3, 3] + [0.0, 0.0, 0.5 * height]
    poses = []
    for elevation in (20.0, 45.0, 70.0):
        e, azimuth = np.radians(elevation), 0.7
        eye = target + 0.7 * np.array(
            [np.cos(e) * np.cos(azimuth), np.cos(e) * np.sin(azimuth), np.sin(e)]
        )
        poses.append(look_at(eye, target, 0.0))
    scene.set_poses(np.stack(poses))
    bins = np.arange(0.0, 0.5, 0.01)
    occupied, tops, occupied_cam, tops_cam = [], [], [], []
    for view in range(3):
        frame = scene.render(view, color=False).frame
        _, pixel_index, crops = FrameCropper().crops(frame)
        truth = frame.ground_truth.object_ids.reshape(-1)
        crop = max(crops, key=lambda c: int((truth[pixel_index[c.rows]] == 1).sum()))
        assert crop.up_source is UpSource.SUPPORT_PLANE
        for values, occ, top in (
            (crop.normalised[:, 2] * crop.scale, occupied, tops),
            (-crop.points[crop.sample][:, 1], occupied_cam, tops_cam),
        ):
            h = values - values.min()
            occ.append(np.histogram(h, bins)[0] / len(h) > 0.005)
            top.append(float(np.percentile(h, 98)))

    def worst_iou(occ: list[np.ndarray]) -> float:
        return min(float((a & b).sum() / (a | b).sum()) for a in occ for b in occ)

    assert worst_iou(occupied) >= 0.9, occupied
    assert max(tops) - min(tops) < 0.01 and abs(np.mean(tops) - height) < 0.015, (tops, height)
    # the test can fail: without the object frame the same crops disagree
    assert worst_iou(occupied_cam) < 0.7 and max(tops_cam) - min(tops_cam) > 0.05, tops_cam
