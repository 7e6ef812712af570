"""Noise-free synthetic frames with known geometry: a tilted plane and a box in front of it."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from depth_frames import depth_frame

from afford_logs.types import DepthFrame, GroundTruth, Intrinsics

# plane n . p = d in the depth optical frame (tilted floor/wall seen from the camera)
PLANE_N = np.array([0.0, -0.5, -1.0]) / np.linalg.norm([0.0, -0.5, -1.0])
PLANE_D = -1.2
BOX_Z = 0.8  # the box's front face, parallel to the image plane
T_COLOR_DEPTH = np.array(
    [
        [0.9998, -0.0103, 0.0129, 0.0147],
        [0.0103, 0.9999, 0.0002, 0.0003],
        [-0.0129, -0.0000, 0.9999, 0.0003],
        [0, 0, 0, 1.0],
    ]
)
T_COLOR_DEPTH[:3, :3] = (
    np.linalg.svd(T_COLOR_DEPTH[:3, :3])[0] @ np.linalg.svd(T_COLOR_DEPTH[:3, :3])[2]
)


def pose(yaw_deg: float, t: tuple[float, float, float]) -> np.ndarray:
    """A 4x4 pose: a rotation of ``yaw_deg`` about z, then the translation ``t``."""
    a = np.deg2rad(yaw_deg)
    T = np.eye(4)
    T[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    T[:3, 3] = t
    return T


def intrinsics(w: int, h: int) -> Intrinsics:
    f = 390.0 * w / 640
    return Intrinsics(w, h, f, f * 1.001, (w - 1) / 2 + 1.3, (h - 1) / 2 - 0.7)


def color_intrinsics(w: int, h: int) -> Intrinsics:
    f = 613.0 * w / 640
    return Intrinsics(w, h, f, f, w / 2, h / 2)


def scene_depth(w: int, h: int, k: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Return exact depth (H, W) float32 and the box mask; the plane recedes with k."""
    intr = intrinsics(w, h)
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], axis=-1)
    z = (PLANE_D - 0.01 * k) / (rays @ PLANE_N)
    box = (u > w * 0.35) & (u < w * 0.6) & (v > h * 0.4) & (v < h * 0.75)
    z[box] = BOX_Z
    depth = z.astype(np.float32)
    depth[0, :3] = 0.0  # a few holes
    return depth, box


def make_frames(
    n: int = 3,
    w: int = 64,
    h: int = 48,
    *,
    color: bool = True,
    gt: bool = True,
    depth_scale: float = 0.001,
    frame_id: str = "camera_depth_optical_frame",
) -> list[DepthFrame]:
    out = []
    for k in range(n):
        depth, box = scene_depth(w, h, k)
        # quantise exactly as a 16-bit recording stores it, so round trips compare equal
        depth = (np.rint(depth / depth_scale) * depth_scale).astype(np.float32)
        rgb = None
        if color:
            v, u = np.mgrid[0:h, 0:w]
            rgb = np.stack([u * 255 // w, v * 255 // h, np.full_like(u, 40 + k)], -1).astype(
                np.uint8
            )
        truth = None
        if gt:
            ids = box.astype(np.uint16)
            truth = GroundTruth(object_ids=ids, affordance_ids=(ids * 3).astype(np.uint8))
        out.append(
            depth_frame(
                k,
                depth,
                intrinsics(w, h),
                stamp0_ns=1_700_000_000_000_000_000,
                frame_id=frame_id,
                depth_scale=depth_scale,
                color=rgb,
                color_intrinsics=color_intrinsics(w, h) if color else None,
                color_frame_id="camera_color_optical_frame" if color else None,
                T_color_depth=T_COLOR_DEPTH.copy() if color else None,
                ground_truth=truth,
            )
        )
    return out


@pytest.fixture
def scene() -> SimpleNamespace:
    """The synthetic scene: ``make_frames(...)``, its plane, box and extrinsics; ``pose``."""
    return SimpleNamespace(
        make_frames=make_frames,
        plane_n=PLANE_N,
        plane_d=PLANE_D,
        box_z=BOX_Z,
        T_color_depth=T_COLOR_DEPTH,
        intrinsics=intrinsics,
        scene_depth=scene_depth,
        pose=pose,
    )
