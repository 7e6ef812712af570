"""Training augmentation that matches the object frame infer feeds the model.

A crop at inference is expressed in a gravity-aligned object frame (z along the support
plane's normal, x the camera's horizontal view direction) and normalised to the unit sphere
(OpenAD). What that frame leaves free, training varies:

- **yaw** about z, uniform in [0, 360) degrees: the camera can look at an object from any
  side, so yaw is camera-relative and carries no meaning;
- **tilt**: a rotation about a random horizontal axis by an angle uniform in
  [0, ``tilt_deg``] (5 degrees by default), the error of a support-plane fit or an
  accelerometer's gravity on a real scan;
- **scale**: uniform in ``scale`` ([0.85, 1.1] by default) about the centroid; the unit-sphere
  normalisation is set by the farthest point, so a stray point (a flying pixel, a fragment of
  the table rim) shrinks the object and clouds seldom fill the sphere exactly;
- **jitter**: Gaussian noise of ``jitter`` (0.005 of the unit radius, about 0.5 mm on a 10 cm
  object, clipped at 3 sigma) on the coordinates the network reads; neighbourhoods are not
  recomputed for it (see below).

Rotations and a uniform scale keep every distance order, so a cloud's cached neighbourhoods
(:mod:`afford_logs.model.structure`) stay exact for the augmented cloud: these are applied to
the coordinates after grouping. Jitter changes distances, so it is applied to the coordinates
as features only, never to the neighbourhoods. Per-axis scaling is not used for that reason.
Sensor noise of the D435 model itself is in the data (partial views and scan crops are
generated with it), not added here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor


@dataclass(frozen=True)
class AugmentConfig:
    """Ranges of :func:`augment`; ``AugmentConfig.off()`` changes nothing."""

    yaw: bool = True
    tilt_deg: float = 5.0
    scale: tuple[float, float] = (0.85, 1.1)
    jitter: float = 0.005

    @classmethod
    def off(cls) -> AugmentConfig:
        """No augmentation (evaluation, and runs that compare without it)."""
        return cls(yaw=False, tilt_deg=0.0, scale=(1.0, 1.0), jitter=0.0)

    @property
    def enabled(self) -> bool:
        return self != AugmentConfig.off()


def random_rotations(batch: int, cfg: AugmentConfig, *, generator: torch.Generator) -> Tensor:
    """Return (B, 3, 3) rotations: a yaw about z, then a tilt about a random horizontal axis."""
    yaw = torch.rand(batch, generator=generator) * 2 * math.pi if cfg.yaw else torch.zeros(batch)
    c, s = torch.cos(yaw), torch.sin(yaw)
    zero, one = torch.zeros(batch), torch.ones(batch)
    r_yaw = torch.stack([c, -s, zero, s, c, zero, zero, zero, one], dim=1).view(batch, 3, 3)
    tilt = torch.rand(batch, generator=generator) * math.radians(cfg.tilt_deg)
    axis_angle = torch.rand(batch, generator=generator) * 2 * math.pi
    axis = torch.stack([torch.cos(axis_angle), torch.sin(axis_angle), zero], dim=1)  # (B, 3)
    return axis_rotation(axis, tilt) @ r_yaw


def axis_rotation(axis: Tensor, angle: Tensor) -> Tensor:
    """Rodrigues: (B, 3, 3) rotations by ``angle`` (B,) about unit ``axis`` (B, 3)."""
    x, y, z = axis.unbind(-1)
    zero = torch.zeros_like(x)
    k = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=1).view(-1, 3, 3)
    eye = torch.eye(3).expand_as(k)
    s, c = torch.sin(angle).view(-1, 1, 1), torch.cos(angle).view(-1, 1, 1)
    return eye + s * k + (1 - c) * (k @ k)


def augment(xyz: Tensor, cfg: AugmentConfig, *, generator: torch.Generator) -> Tensor:
    """Return augmented copies of centred clouds ``xyz`` (B, N, 3) (see the module docstring).

    Random numbers come from ``generator`` (CPU), so a run is repeatable and resumable; the
    result is on ``xyz``'s device.
    """
    if not cfg.enabled:
        return xyz
    b, n, _ = xyz.shape
    rot = random_rotations(b, cfg, generator=generator)  # (B, 3, 3)
    lo, hi = cfg.scale
    scale = lo + (hi - lo) * torch.rand(b, generator=generator)  # (B,)
    transform = (rot * scale.view(b, 1, 1)).to(xyz.device, xyz.dtype)
    out = xyz @ transform.transpose(1, 2)  # (B, N, 3)
    if cfg.jitter > 0:
        noise = torch.randn(b, n, 3, generator=generator) * cfg.jitter
        out = out + noise.clamp_(-3 * cfg.jitter, 3 * cfg.jitter).to(xyz.device, xyz.dtype)
    return out


def cloud_generators(seed: int, epoch: int, rows: NDArray[np.int64]) -> list[torch.Generator]:
    """One generator per cloud, seeded by (seed, epoch, cloud): augmentation that does not
    depend on how the batch was split over processes, nor on where a run was resumed."""
    return [
        torch.Generator().manual_seed(int(seed) * 1_000_003 + epoch * 100_003 + int(r))
        for r in rows
    ]


def augment_clouds(
    xyz: torch.Tensor, rows: NDArray[np.int64], *, seed: int, epoch: int
) -> torch.Tensor:
    """Augment each cloud of ``xyz`` (B, N, 3) with its own (seed, epoch, cloud) draw."""
    cfg = AugmentConfig()
    gens = cloud_generators(seed, epoch, rows)
    return torch.cat([augment(xyz[i : i + 1], cfg, generator=g) for i, g in enumerate(gens)])
