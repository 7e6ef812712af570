"""What a RealSense D435 makes of a perfect image: intrinsics, extrinsics, depth errors.

Constants are of the kind a D435 reports at 640x480 (the depth stream is the left imager's,
the right imager 50 mm to its right, the RGB camera about 15 mm to its left). The depth error
model follows the stereo matcher:

- noise with a standard deviation growing with the square of the depth (sigma = k z^2,
  k = 0.0015 / m: 1.5 mm at 1 m, 6 mm at 2 m; a disparity error of ~0.03 px),
- millimetre quantisation (the 1 mm depth unit),
- the invalid band on the left of foreground objects where the right imager cannot see the
  background (as wide as the disparity step fx B (1/z_near - 1/z_far)),
- holes next to depth discontinuities and at grazing angles, a few random dropouts,
- the 0.2-6 m range.

A D435i also has an accelerometer (:func:`accelerometer_reading`): at rest it reads the
reaction to gravity, 9.81 m/s^2 pointing up, with a bias of up to 0.1 m/s^2 per axis (one per
recording) and a noise of 0.02 m/s^2 (BMI055-like; together under a degree on the direction of
up).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from afford_logs.types import Intrinsics

# A D435 at 640x480 (values of the kind a unit reports). The depth stream is the left imager.
DEPTH_INTRINSICS_640 = Intrinsics(
    width=640, height=480, fx=388.2, fy=388.2, cx=321.4, cy=238.6, distortion=(0.0,) * 5
)
COLOR_INTRINSICS_640 = Intrinsics(
    width=640, height=480, fx=613.4, fy=613.6, cx=322.3, cy=241.5, distortion=(0.0,) * 5
)
STEREO_BASELINE_M = 0.050  # left to right imager, along +x of the depth optical frame
# rs2 depth-to-colour extrinsics: p_color = R p_depth + t; the RGB camera sits ~15 mm to the
# left (-x) of the left imager, rotated by a fraction of a degree.
T_COLOR_DEPTH_ROTVEC = (0.0011, -0.0023, 0.0007)
T_COLOR_DEPTH_T = (0.01475, 0.00012, 0.00031)

MIN_RANGE_M = 0.2
MAX_RANGE_M = 6.0
NOISE_K_PER_M = 0.0015  # sigma_z = k z^2: 1.5 mm at 1 m, 6 mm at 2 m
GRAVITY_MPS2 = 9.80665
ACCEL_BIAS_MPS2 = 0.1  # per axis, one per recording
ACCEL_NOISE_MPS2 = 0.02


def scaled_intrinsics(
    base: Intrinsics, *, width: int, height: int, scale: float | None = None
) -> Intrinsics:
    """Return ``base`` rescaled to a ``width`` x ``height`` image.

    The scale is width / base.width and height / base.height unless ``scale`` is given (a
    grid of 2x2 blocks is ``scale=0.5``, its last block may hang over an odd edge).
    """
    sx, sy = (scale, scale) if scale else (width / base.width, height / base.height)
    return Intrinsics(
        width=width,
        height=height,
        fx=base.fx * sx,
        fy=base.fy * sy,
        cx=(base.cx + 0.5) * sx - 0.5,
        cy=(base.cy + 0.5) * sy - 0.5,
        distortion_model=base.distortion_model,
        distortion=base.distortion,
    )


def color_depth_extrinsics() -> NDArray[np.float64]:
    """Return ``T_color_depth`` (4, 4): depth optical frame -> colour optical frame."""
    T = np.eye(4)
    T[:3, :3] = _rotvec_to_matrix(np.asarray(T_COLOR_DEPTH_ROTVEC))
    T[:3, 3] = T_COLOR_DEPTH_T
    return T


def _rotvec_to_matrix(rv: NDArray[np.float64]) -> NDArray[np.float64]:
    angle = float(np.linalg.norm(rv))
    if angle < 1e-12:
        return np.eye(3)
    kx, ky, kz = rv / angle
    Kx = np.array([[0.0, -kz, ky], [kz, 0.0, -kx], [-ky, kx, 0.0]])
    return np.eye(3) + np.sin(angle) * Kx + (1.0 - np.cos(angle)) * (Kx @ Kx)


def apply_depth_noise(
    clean: NDArray[np.float32],
    *,
    cos_incidence: NDArray[np.float32],
    fx: float,
    rng: np.random.Generator,
) -> NDArray[np.float32]:
    """Return what a D435 reports for a perfect z-depth image ``clean`` (H, W), 0 = no depth.

    ``cos_incidence`` (H, W) is |cos| of the angle between each pixel's ray and the surface,
    ``fx`` the depth stream's focal length in pixels (the disparity is fx B / z).
    """
    h, w = clean.shape
    valid = clean > 0
    z = np.where(valid, clean, np.float32(np.inf))
    # Right-imager occlusion: pixel u is hidden when a pixel to its right lands at or left of
    # it in the right image (u' - d' <= u - d, d = fx B / z): the band left of objects.
    fb = np.float32(fx * STEREO_BASELINE_M)
    columns = np.arange(w, dtype=np.float32)[None, :]
    right_u = np.where(valid, columns - fb / z, np.float32(np.inf))
    suffix_min = np.minimum.accumulate(right_u[:, ::-1], axis=1)[:, ::-1]
    holes = np.zeros((h, w), bool)
    holes[:, :-1] = suffix_min[:, 1:] < right_u[:, :-1] - 0.5
    # Depth discontinuities: the matcher fails next to a jump of more than 3 %.
    u = rng.random((h, w), dtype=np.float32)
    dz_x = np.abs(np.diff(clean, axis=1)) > 0.03 * np.minimum(z[:, 1:], z[:, :-1]) + 0.005
    dz_y = np.abs(np.diff(clean, axis=0)) > 0.03 * np.minimum(z[1:], z[:-1]) + 0.005
    jump = np.zeros((h, w), bool)
    jump[:, 1:] |= dz_x
    jump[:, :-1] |= dz_x
    jump[1:] |= dz_y
    jump[:-1] |= dz_y
    holes |= jump & (u < 0.6)
    # Grazing angles: little projector texture survives below ~6 degrees of incidence.
    holes |= (cos_incidence < 0.1) & (u < 0.8)
    holes |= u > 0.997  # random dropouts
    sigma = np.float32(NOISE_K_PER_M) * clean * clean
    noisy = clean + sigma * rng.standard_normal((h, w), dtype=np.float32)
    noisy = np.round(noisy * np.float32(1000.0)) * np.float32(0.001)  # the 1 mm depth unit
    keep = valid & ~holes & (noisy >= MIN_RANGE_M) & (noisy <= MAX_RANGE_M)
    return np.where(keep, noisy, np.float32(0))


def accelerometer_reading(
    R_world_depth: NDArray[np.float64], *, seed: tuple[int, int], noise: bool = True
) -> NDArray[np.float64]:
    """Return what a still D435i reads (3,) m/s^2 in its depth optical frame.

    ``R_world_depth`` (3, 3): the depth optical frame's axes in a z-up world. The reaction to
    gravity (up, :data:`GRAVITY_MPS2`) plus, with ``noise``, a bias uniform in
    +-:data:`ACCEL_BIAS_MPS2` (from ``seed[0]``, the recording's) and Gaussian noise of
    :data:`ACCEL_NOISE_MPS2` per axis (from ``seed``, the recording's and the frame's).
    """
    up_depth = np.asarray(R_world_depth, np.float64).T @ np.array([0.0, 0.0, GRAVITY_MPS2])
    if not noise:
        return up_depth
    bias = np.random.default_rng([seed[0], 0xB1A5]).uniform(-ACCEL_BIAS_MPS2, ACCEL_BIAS_MPS2, 3)
    sample = np.random.default_rng([seed[0], 0xACCE1, seed[1]]).normal(0.0, ACCEL_NOISE_MPS2, 3)
    return up_depth + bias + sample
