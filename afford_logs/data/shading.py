"""The colour stream of a synthetic recording: materials, per-part colours, shading.

Background geometry has a material (wood table top with a grain, checkered floor, walls,
metal legs); object triangles carry a colour per part (one hue per object). Shading is
two-sided Lambert from a ceiling light plus a weak headlight, so no face is black. The image
is shaded at half resolution and upsampled bilinearly (:func:`upsample2`): a quarter of the
rays, and edges as soft as a real colour stream's after demosaicing and compression.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

# Materials of the background geometry (object triangles carry their own colours).
OBJECT, WOOD, FLOOR, WALL, METAL = range(5)
MATERIAL_RGB = np.array(
    [[0, 0, 0], [0.58, 0.40, 0.24], [0.52, 0.50, 0.47], [0.86, 0.85, 0.80], [0.25, 0.25, 0.27]],
    np.float32,
)
SKY_RGB = np.array([[0.8, 0.82, 0.86]], np.float32)
"""Colour of a ray that hits nothing."""
LIGHT_DIR = (np.array([0.35, -0.25, 1.0]) / np.linalg.norm([0.35, -0.25, 1.0])).astype(np.float32)
"""Direction towards the ceiling light (world frame, unit length)."""


def part_colors(n: int, rng: np.random.Generator) -> NDArray[np.float32]:
    """Return (n, 3) colours in 0-1: one hue per object, parts varied in shade and hue."""
    hue = rng.uniform(0, 1)
    out = np.empty((n, 3), np.float32)
    for i in range(n):
        h = (hue + 0.09 * i + rng.uniform(-0.02, 0.02)) % 1.0
        s = rng.uniform(0.45, 0.85)
        v = rng.uniform(0.55, 0.95) if i == 0 else rng.uniform(0.3, 0.9)
        out[i] = _hsv_to_rgb(h, s, v)
    return out


def _hsv_to_rgb(h: float, s: float, v: float) -> tuple[float, float, float]:
    i = int(h * 6) % 6
    f = h * 6 - int(h * 6)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    return [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i]


def shade(
    base: NDArray[np.float32],
    *,
    material: NDArray[np.int64],
    t_hit: NDArray[np.float32],
    dirs: NDArray[np.float32],
    normals: NDArray[np.float32],
    eye: NDArray[np.float32],
    inv_norm: NDArray[np.float64],
) -> NDArray[np.float32]:
    """Return the shaded colours (N, 3) in 0-255 of N ray hits.

    ``base`` (N, 3) surface colours in 0-1 (modified in place by the wood and floor patterns),
    ``material`` (N,) per hit (-1: no hit, left unshaded), ``t_hit`` (N,) and ``dirs`` (N, 3)
    the ray parameters (world frame, z = 1 in the camera), ``normals`` (N, 3), ``eye`` (3,) the
    camera centre, ``inv_norm`` (N,) 1 / |dirs|.
    """
    for kind in (WOOD, FLOOR):
        rows = np.flatnonzero(material == kind)
        x = eye[0] + dirs[rows, 0] * t_hit[rows]  # world x, y of the hit points
        y = eye[1] + dirs[rows, 1] * t_hit[rows]
        if kind == WOOD:
            pattern = 0.85 + 0.15 * np.sin(2 * np.pi * (x * 40.0 + 1.5 * np.sin(y * 7.0 + 5.0 * x)))
        else:
            pattern = 0.9 + 0.1 * ((np.floor(x * 2.0) + np.floor(y * 2.0)) % 2)
        base[rows] *= pattern[:, None]
    n_dot_view = np.einsum("ij,ij->i", normals, dirs) * inv_norm  # < 0: faces us
    n_dot_light = np.einsum("ij,j->i", normals, LIGHT_DIR) * -np.sign(n_dot_view)
    light = 0.30 + 0.55 * np.clip(n_dot_light, 0, None) + 0.15 * np.abs(n_dot_view)
    light[material < 0] = 1.0
    return base * (light * np.float32(255.0))[:, None]


def upsample2(img: NDArray[np.float32]) -> NDArray[np.float32]:
    """Bilinearly upsample an (h, w, C) image to (2h, 2w, C), pixel centres aligned."""

    def along(a: NDArray[np.float32], axis: int) -> NDArray[np.float32]:
        shape = list(a.shape)
        shape[axis] *= 2
        out = np.empty(shape, a.dtype)
        src, dst = np.moveaxis(a, axis, 0), np.moveaxis(out, axis, 0)
        step = np.diff(src, axis=0)
        step *= 0.25
        # full-res pixel 2j sits at j - 1/4, pixel 2j + 1 at j + 1/4 (edges clamp)
        np.subtract(src[1:], step, out=dst[2::2])
        np.add(src[:-1], step, out=dst[1:-1:2])
        dst[0] = src[0]
        dst[-1] = src[-1]
        return out

    return along(along(img, 0), 1)
