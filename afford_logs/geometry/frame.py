"""The object frame: the gravity-aligned frame every crop is given to the model in.

Training shapes stand z-up on z = 0; a crop from a depth camera is in the camera optical frame
(x right, y down, z forward). Before the model, each crop is rotated into the object frame:

- z along "up": the normal of the support plane the objects stand on (pointing away from the
  table), else the recording's accelerometer (at rest it reads the reaction to gravity, which
  points up), else the camera's -y (right for a level camera, wrong by the camera's pitch);
- x the horizontal direction of the camera's view: the optical axis projected onto the plane
  normal to z (the camera sees the object's -x side), so yaw is camera-relative;
- y = z cross x; origin and scale are the OpenAD normalisation's (centroid, unit sphere).

:class:`afford_logs.types.UpSource` says which source gave "up". The rotation is kept as
``R_cam_object`` (3, 3): its columns are the object frame's axes in the camera frame, so
``p_cam = centroid + scale * R_cam_object @ p_object``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from afford_logs.geometry.localize import Localization
from afford_logs.types import UpSource

CAMERA_UP: NDArray[np.float64] = np.array([0.0, -1.0, 0.0])
"""The camera's up in its optical frame (-y): the last resort for "up"."""
OPTICAL_AXIS: NDArray[np.float64] = np.array([0.0, 0.0, 1.0])
"""The direction a camera looks in, in its optical frame."""
PARALLEL_DEG = 10.0
"""A forward direction this close to up says nothing about yaw: the fallback is used."""
MIN_ACCEL_MPS2 = 2.0
"""An accelerometer reading weaker than this (free fall, a broken stream) gives no "up"."""


def unit_vector(v: ArrayLike, *, what: str = "vector") -> NDArray[np.float64]:
    """Return ``v`` (3,) scaled to length 1; ValueError when it is not a finite nonzero 3-vector."""
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    norm = float(np.linalg.norm(a)) if a.size == 3 else 0.0
    if a.size != 3 or not np.isfinite(a).all() or norm < 1e-9:
        raise ValueError(f"{what} must be a finite nonzero 3-vector, got {a.tolist()}")
    return a / norm  # type: ignore[no-any-return]


def object_rotation(
    *,
    up: ArrayLike,
    forward: ArrayLike = OPTICAL_AXIS,
    fallback: ArrayLike = CAMERA_UP,
) -> NDArray[np.float64]:
    """Return ``R_cam_object`` (3, 3): columns x, y, z of the object frame in the cloud's frame.

    z = ``up``; x = ``forward`` projected onto the plane normal to z (for a camera, its optical
    axis); y = z cross x. When ``forward`` is within :data:`PARALLEL_DEG` of ``up`` (a camera
    looking straight down) ``fallback`` is projected instead: for a camera its -y, the image's
    up, which is where a camera tilting down towards the vertical was looking.
    """
    z = unit_vector(up, what="up")
    x = np.zeros(3)
    for candidate in (forward, fallback, (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)):
        f = unit_vector(candidate, what="forward")
        x = f - (f @ z) * z
        if np.linalg.norm(x) > np.sin(np.radians(PARALLEL_DEG)):
            break
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def frame_up(
    localization: Localization, *, accel_mps2: ArrayLike | None = None
) -> tuple[NDArray[np.float64], UpSource]:
    """Return "up" (3,) in the camera frame and its source, for one frame's crops.

    The support plane's normal when the localizer found one; else the accelerometer reading
    ``accel_mps2`` (3,) in the depth optical frame when it is given and at least
    :data:`MIN_ACCEL_MPS2`; else the camera's -y.
    """
    if localization.support_normal is not None:
        return unit_vector(localization.support_normal), UpSource.SUPPORT_PLANE
    if accel_mps2 is not None:
        a = np.asarray(accel_mps2, np.float64).reshape(-1)
        if a.size == 3 and np.isfinite(a).all() and np.linalg.norm(a) >= MIN_ACCEL_MPS2:
            return unit_vector(a), UpSource.ACCELEROMETER
    return CAMERA_UP.copy(), UpSource.CAMERA


def tilt_deg(a: ArrayLike, b: ArrayLike) -> float:
    """Return the angle in degrees between two directions (3,)."""
    u, v = unit_vector(a), unit_vector(b)
    return float(np.degrees(np.arccos(np.clip(u @ v, -1.0, 1.0))))
