"""The camera of a synthetic recording: a smooth arc around the objects and a device clock.

The camera moves like a wrist or head camera of a robot: azimuth, elevation, distance
(0.6-1.4 m), roll and the point looked at each drift as a slow sine of random period and
phase. Header stamps follow a device clock: an epoch-like start, a few ppm of drift and
microsecond steps. World frame z up; camera frames are optical (x right, y down, z forward).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from afford_logs.data.primitives import rot_z

FPS = 30
STAMP_BASE_NS = 1_765_500_000_000_000_000  # device global time (host-epoch mapped), ~Dec 2025


def look_at(
    eye: NDArray[np.float64], target: NDArray[np.float64], roll: float
) -> NDArray[np.float64]:
    """Return T_world_camera (4, 4) of an optical frame at ``eye`` looking at ``target``."""
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.array([0.0, 0.0, 1.0]))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=1) @ rot_z(roll)  # roll about the optical axis
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = eye
    return T


def sample_arc(
    rng: np.random.Generator, *, target: NDArray[np.float64], frames: int
) -> NDArray[np.float64]:
    """Return the poses (F, 4, 4) T_world_camera of one random arc looking near ``target`` (3,)."""
    t = np.arange(frames) / FPS
    two_pi = 2 * np.pi

    def wave(amplitude: float, period_lo: float, period_hi: float) -> NDArray[np.float64]:
        return amplitude * np.sin(
            two_pi * t / rng.uniform(period_lo, period_hi) + rng.uniform(0, two_pi)
        )

    azimuth = rng.uniform(0, two_pi) + wave(rng.uniform(0.35, 0.8), 9.0, 16.0)
    elevation = rng.uniform(np.radians(32), np.radians(55)) + wave(np.radians(6), 7.0, 12.0)
    distance = np.clip(rng.uniform(0.75, 1.15) + wave(rng.uniform(0.05, 0.18), 6.0, 11.0), 0.6, 1.4)
    roll = rng.uniform(-0.05, 0.05) + wave(0.03, 5.0, 9.0)
    targets = target + np.stack(
        [wave(0.03, 6.0, 10.0), wave(0.03, 6.0, 10.0), wave(0.015, 5.0, 8.0)], 1
    )
    eyes = targets + distance[:, None] * np.stack(
        [
            np.cos(elevation) * np.cos(azimuth),
            np.cos(elevation) * np.sin(azimuth),
            np.sin(elevation),
        ],
        1,
    )
    return np.stack([look_at(e, g, r) for e, g, r in zip(eyes, targets, roll, strict=True)])


def device_stamps(rng: np.random.Generator, *, frames: int) -> NDArray[np.int64]:
    """Return the header stamps (F,) in ns of ``frames`` frames at :data:`FPS` on a device clock."""
    start = STAMP_BASE_NS + int(rng.integers(0, 10**12)) * 1000
    period = 1e9 / FPS * (1.0 + rng.uniform(-30e-6, 30e-6))
    return start + np.round(np.arange(frames) * period / 1000.0).astype(np.int64) * 1000
