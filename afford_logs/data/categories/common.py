"""Helpers shared by the category builders: lathed vessels, hinged doors, legs, key grids."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from afford_logs.data import primitives as pr
from afford_logs.data.primitives import PartMesh

Builder = Callable[[np.random.Generator, PartMesh], None]


def lathe_parts(
    m: PartMesh, points: Sequence[tuple[float, float]], parts: Sequence[str], **kw: object
) -> None:
    """Revolve a profile whose segment i (points i -> i + 1) belongs to ``parts[i]``."""
    v, t, seg = pr.lathe(np.asarray(points), **kw)  # type: ignore[arg-type]
    m.add_tagged((v, t, seg), dict(enumerate(parts)))


def smooth(z: NDArray[np.float64], zc: Sequence[float], rc: Sequence[float]) -> NDArray[np.float64]:
    """Cosine-smoothed interpolation of control radii ``rc`` at heights ``zc``."""
    zc_a, rc_a = np.asarray(zc), np.asarray(rc)
    i = np.clip(np.searchsorted(zc_a, z, side="right") - 1, 0, len(zc_a) - 2)
    f = np.clip((z - zc_a[i]) / (zc_a[i + 1] - zc_a[i]), 0.0, 1.0)
    w = (1 - np.cos(np.pi * f)) / 2
    return rc_a[i] + (rc_a[i + 1] - rc_a[i]) * w


def walled_vessel(
    m: PartMesh,
    z: NDArray[np.float64],
    r: NDArray[np.float64],
    *,
    wall: float,
    floor: float,
    lip: float,
    outer_parts: Callable[[float], str],
    rim: str,
    inside: str,
    base: str,
    resolution: int = 32,
) -> None:
    """Lathe a hollow vessel: outer wall r(z), a rounded lip, the inner wall r(z) - wall.

    The band within ``lip`` of the top (outside and inside) and the lip itself belong to
    ``rim``; the rest of the outside is labelled by ``outer_parts(z)``, the inside ``inside``.
    """
    top = z[-1]
    z_lip = top - lip
    zz = np.unique(np.concatenate([z, [z_lip]]))
    rr = np.interp(zz, z, r)
    pts: list[tuple[float, float]] = [(0.0, 0.0), (rr[0] * 0.9, 0.0), (rr[0], min(0.004, zz[1]))]
    parts = [base, base]
    for zi, ri in zip(zz[1:], rr[1:], strict=True):
        if zi <= pts[-1][1]:
            continue
        mid = (pts[-1][1] + zi) / 2
        parts.append(rim if mid >= z_lip else outer_parts(mid))
        pts.append((ri, zi))
    r_top = rr[-1]
    pts += [(r_top - wall / 2, top + wall * 0.4), (r_top - wall, top)]
    parts += [rim, rim]
    inner_z = zz[(zz > floor) & (zz < top)][::-1]
    for zi in inner_z:
        ri = float(np.interp(zi, zz, rr)) - wall
        parts.append(rim if (pts[-1][1] + zi) / 2 >= z_lip else inside)
        pts.append((max(ri, 0.001), zi))
    parts += [inside, inside]
    pts += [(max(float(np.interp(floor, zz, rr)) - wall, 0.001), floor), (0.0, floor)]
    lathe_parts(m, pts, parts, resolution=resolution)


def hinged_box(
    m: PartMesh,
    size: tuple[float, float, float],
    center: NDArray[np.float64],
    hinge_x: float,
    angle: float,
    part: str,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Add a door leaf (w, t, h) hinged about a vertical axis at x = hinge_x on its back edge.

    A positive ``angle`` swings it open towards the front (-y). Returns the rotation and pivot
    so that handles can follow the leaf.
    """
    pivot = np.array([hinge_x, center[1] + size[1] / 2, 0.0])
    sign = 1.0 if hinge_x < center[0] else -1.0
    R = pr.rot_z(-sign * angle)
    m.add(part, pr.box(size, center), R=R, pivot=pivot)
    return R, pivot


def open_angle(rng: np.random.Generator, lo: float, hi: float, p_closed: float = 0.5) -> float:
    return 0.0 if rng.random() < p_closed else float(np.deg2rad(rng.uniform(lo, hi)))


def legs(
    m: PartMesh,
    part: str,
    xy: NDArray[np.float64],
    height: float,
    z0: float,
    rng: np.random.Generator,
    *,
    max_side: float,
) -> None:
    if rng.random() < 0.5:
        side = rng.uniform(0.55, 1.0) * max_side
        for x, y in xy:
            m.add(part, pr.box((side, side, height), (x, y, z0 + height / 2)))
    else:
        radius = rng.uniform(0.3, 0.5) * max_side
        for x, y in xy:
            m.add(part, pr.cylinder(radius, height, (x, y, z0 + height / 2), resolution=12))


def key_grid(
    m: PartMesh,
    part: str,
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    z: float,
    rows: int,
    key_h: float,
    rng: np.random.Generator,
) -> None:
    pitch = (y_range[1] - y_range[0]) / rows
    cols = max(8, int((x_range[1] - x_range[0]) / pitch))
    px = (x_range[1] - x_range[0]) / cols
    gx, gy = np.meshgrid(
        x_range[0] + (np.arange(cols) + 0.5) * px, y_range[0] + (np.arange(1, rows) + 0.5) * pitch
    )
    centers = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, z + key_h / 2)], -1)
    m.add(part, pr.boxes(centers, (px * 0.82, pitch * 0.82, key_h)))
    # bottom row: space bar between short keys
    y0 = y_range[0] + 0.5 * pitch
    space = (x_range[1] - x_range[0]) * rng.uniform(0.35, 0.5)
    m.add(
        part,
        pr.box((space, pitch * 0.82, key_h), ((x_range[0] + x_range[1]) / 2, y0, z + key_h / 2)),
    )
    side = ((x_range[1] - x_range[0]) - space) / 2
    n_side = max(1, int(side / px))
    for sx in (-1, 1):
        xs = (x_range[0] + x_range[1]) / 2 + sx * (
            space / 2 + (np.arange(n_side) + 0.5) * side / n_side
        )
        centers = np.stack([xs, np.full(n_side, y0), np.full(n_side, z + key_h / 2)], -1)
        m.add(part, pr.boxes(centers, (side / n_side * 0.82, pitch * 0.82, key_h)))
