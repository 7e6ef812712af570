"""The accelerometer stream: written like a D435i's in each layout, read back in the depth frame."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from afford_logs.geometry.frame import tilt_deg
from afford_logs.io.bags import open_recording
from afford_logs.io.writers import write_recording

NAMES = {
    "realsense-ros1": "rec.bag",
    "realsense-ros2": "rec.mcap",
    "sdk-bag": "rec.bag",
    "sdk-bag-249": "rec.bag",
}


@pytest.fixture(scope="module")
def frames() -> list:
    from afford_logs.data.scenes import SceneConfig, render_frames

    cfg = SceneConfig(frames=3, objects=1, seed=5, width=96, height=72)
    return list(render_frames(cfg))


def _imu_mount(deg: float) -> np.ndarray:
    """T_accel_depth of an IMU turned ``deg`` about the optical axis and 1 cm aside."""
    a = np.radians(deg)
    T = np.eye(4)
    T[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    T[:3, 3] = (0.01, 0.0, 0.0)
    return T


@pytest.mark.parametrize("layout", sorted(NAMES))
def test_accelerometer_is_read_back_in_the_depth_frame(
    layout: str, frames: list, tmp_path: Path
) -> None:
    """Frames carry the accelerometer's mean reading in the depth optical frame: the writer
    puts it in the IMU's own axes (turned 30 degrees here), the reader turns it back with the
    recording's extrinsics (SDK tf, realsense-ros extrinsics/depth_to_accel)."""
    path = tmp_path / NAMES[layout]
    write_recording(
        path, layout=layout, frames=frames, progress=False, T_accel_depth=_imu_mount(30)
    )
    with open_recording(path) as rec:
        topic = rec.spec().accel_topic
        assert topic is not None and topic.endswith(("accel/sample", "Accel_0/imu/data"))
        assert rec.info()["accel_topic"] == topic
        got = list(rec.depth_frames())
    assert len(got) == 3
    for frame, want in zip(got, frames, strict=True):
        assert frame.accel_mps2 is not None
        # the mean of the samples within 0.1 s: this frame's and its neighbours' (noise only)
        assert tilt_deg(frame.accel_mps2, want.accel_mps2) < 0.5
        assert np.linalg.norm(frame.accel_mps2) == pytest.approx(9.81, abs=0.3)


def test_accelerometer_survives_convert_and_is_absent_where_none_was_recorded(
    frames: list, tmp_path: Path
) -> None:
    from afford_logs.convert import convert_recording

    bag = tmp_path / "rec.bag"
    write_recording(
        bag, layout="sdk-bag", frames=frames, progress=False, T_accel_depth=_imu_mount(-50)
    )
    mcap = tmp_path / "conv.mcap"
    convert_recording(src=bag, dst=mcap, progress=False)
    with open_recording(bag) as a, open_recording(mcap) as b:
        assert b.layout == "afford-mcap" and b.spec().accel_topic == a.spec().accel_topic
        for fa, fb in zip(a.depth_frames(), b.depth_frames(), strict=True):
            np.testing.assert_allclose(fb.accel_mps2, fa.accel_mps2, atol=1e-9)
    # frames without a reading (synth recording --no-accel), and sdk-db3, have no stream
    plain = [dataclasses.replace(f, accel_mps2=None) for f in frames]
    write_recording(tmp_path / "plain.bag", layout="realsense-ros1", frames=plain, progress=False)
    write_recording(tmp_path / "rec.db3", layout="sdk-db3", frames=frames, progress=False)
    for name in ("plain.bag", "rec.db3"):
        with open_recording(tmp_path / name) as rec:
            assert rec.spec().accel_topic is None
            assert all(f.accel_mps2 is None for f in rec.depth_frames())


def test_infer_takes_up_from_the_accelerometer_of_a_recording(tmp_path: Path) -> None:
    """When no plane qualifies as the support, the crops of a recorded frame are z-up along its
    accelerometer (checked against the renderer's true up), and say so."""
    from afford_logs.data.scenes import SceneConfig, build_scene
    from afford_logs.geometry.crops import FrameCropper
    from afford_logs.geometry.localize import LocalizeConfig
    from afford_logs.types import UpSource

    scene = build_scene(SceneConfig(frames=1, objects=2, seed=7, width=320, height=240))
    rendered = scene.render(0)
    bag = tmp_path / "rec.bag"
    write_recording(bag, layout="realsense-ros1", frames=[rendered.frame], progress=False)
    with open_recording(bag) as rec:
        frame = next(iter(rec.depth_frames()))
    true_up = rendered.T_world_depth[:3, :3].T @ [0.0, 0.0, 1.0]
    no_support = FrameCropper(localize=LocalizeConfig(support_cone_deg=0.0))
    _, _, crops = no_support.crops(frame)
    assert crops and all(c.up_source is UpSource.ACCELEROMETER for c in crops)
    assert tilt_deg(crops[0].R_cam_object[:, 2], true_up) < 1.5
    assert tilt_deg([0.0, -1.0, 0.0], true_up) > 20.0  # the camera's -y would be far off
    _, _, crops = FrameCropper().crops(frame)  # with the table found, the table wins
    assert crops[0].up_source is UpSource.SUPPORT_PLANE
    assert tilt_deg(crops[0].R_cam_object[:, 2], true_up) < 0.5
