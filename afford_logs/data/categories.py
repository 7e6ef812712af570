"""One builder per object category: random proportions, part counts and poses, in metres.

Each builder takes a numpy Generator and a :class:`PartMesh` whose part names come from
:data:`afford_logs.data.shapes.PARTS`, and adds its pieces. Frames: z up, front faces -y,
the object is re-centred and put on z = 0 afterwards by ``make_shape``. Size ranges follow
common household objects (a mug 8-12 cm tall, a door 2 m, a table 70-78 cm).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from afford_logs.data import primitives as pr
from afford_logs.data.primitives import PartMesh

Builder = Callable[[np.random.Generator, PartMesh], None]


def _lathe(
    m: PartMesh, points: Sequence[tuple[float, float]], parts: Sequence[str], **kw: object
) -> None:
    """Revolve a profile whose segment i (points i -> i + 1) belongs to ``parts[i]``."""
    v, t, seg = pr.lathe(np.asarray(points), **kw)  # type: ignore[arg-type]
    m.add_tagged((v, t, seg), dict(enumerate(parts)))


def _smooth(
    z: NDArray[np.float64], zc: Sequence[float], rc: Sequence[float]
) -> NDArray[np.float64]:
    """Cosine-smoothed interpolation of control radii ``rc`` at heights ``zc``."""
    zc_a, rc_a = np.asarray(zc), np.asarray(rc)
    i = np.clip(np.searchsorted(zc_a, z, side="right") - 1, 0, len(zc_a) - 2)
    f = np.clip((z - zc_a[i]) / (zc_a[i + 1] - zc_a[i]), 0.0, 1.0)
    w = (1 - np.cos(np.pi * f)) / 2
    return rc_a[i] + (rc_a[i + 1] - rc_a[i]) * w


def _walled_vessel(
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
    _lathe(m, pts, parts, resolution=resolution)


# ---------------------------------------------------------------- tableware


def build_mug(rng: np.random.Generator, m: PartMesh) -> None:
    R, H = rng.uniform(0.035, 0.05), rng.uniform(0.08, 0.12)
    taper = rng.uniform(0.85, 1.12)
    z = np.linspace(0.0, H, 6)
    r = R * (1 + (taper - 1) * z / H)
    _walled_vessel(
        m,
        z,
        r,
        wall=rng.uniform(0.004, 0.007),
        floor=rng.uniform(0.006, 0.01),
        lip=rng.uniform(0.008, 0.013),
        outer_parts=lambda _: "body",
        rim="rim",
        inside="inside",
        base="base",
    )
    z1, z2 = H * rng.uniform(0.15, 0.3), H * rng.uniform(0.7, 0.88)
    zc = (z1 + z2) / 2
    wall_x = float(np.interp(zc, z, r))
    path = pr.arc(
        (wall_x - 0.004, 0, zc),
        rng.uniform(0.022, 0.04),
        (z2 - z1) / 2,
        (1, 0, 0),
        (0, 0, 1),
        -np.pi / 2,
        np.pi / 2,
        n=18,
    )
    m.add("handle", pr.tube(path, rng.uniform(0.004, 0.007), aspect=rng.uniform(1.0, 1.8)))


def build_bottle(rng: np.random.Generator, m: PartMesh) -> None:
    R, hb = rng.uniform(0.028, 0.045), rng.uniform(0.10, 0.19)
    sh, rn, ln = rng.uniform(0.02, 0.05), rng.uniform(0.011, 0.016), rng.uniform(0.03, 0.06)
    top = hb + sh + ln
    waist = R * rng.uniform(0.82, 1.0)
    s = np.linspace(0, 1, 6)[1:]
    pts = [(0.0, 0.0), (R - 0.005, 0.0), (R, 0.006), (waist, hb * 0.5), (R, hb)]
    parts = ["base", "base", "body", "body"]
    for si in s:
        pts.append((rn + (R - rn) * np.cos(np.pi / 2 * si), hb + sh * si))
        parts.append("shoulder")
    pts += [
        (rn, top - 0.012),
        (rn, top - 0.003),
        (rn + 0.0025, top - 0.002),
        (rn + 0.0015, top),
        (rn - 0.002, top),
        (rn - 0.002, top - 0.015),
        (0.0, top - 0.015),
    ]
    parts += ["neck", "mouth", "mouth", "mouth", "mouth", "mouth", "mouth"]
    _lathe(m, pts, parts, resolution=28)


def build_bowl(rng: np.random.Generator, m: PartMesh) -> None:
    R, H = rng.uniform(0.06, 0.11), rng.uniform(0.04, 0.08)
    rf, hf = R * rng.uniform(0.35, 0.55), rng.uniform(0.004, 0.01)
    p = rng.uniform(1.5, 2.5)
    s = np.linspace(0, 1, 9)
    z = np.concatenate([[0.0], hf + (H - hf) * s])
    r = np.concatenate([[rf], rf + (R - rf) * (1 - (1 - s) ** p)])
    _walled_vessel(
        m,
        z,
        r,
        wall=rng.uniform(0.003, 0.006),
        floor=hf + 0.004,
        lip=rng.uniform(0.008, 0.012),
        outer_parts=lambda zi: "foot" if zi < hf else "outside",
        rim="rim",
        inside="inside",
        base="foot",
        resolution=36,
    )


def build_vase(rng: np.random.Generator, m: PartMesh) -> None:
    H = rng.uniform(0.18, 0.35)
    rb, rm, rn = rng.uniform(0.035, 0.06), rng.uniform(0.05, 0.09), rng.uniform(0.025, 0.045)
    zb, zn = H * rng.uniform(0.3, 0.5), H * rng.uniform(0.72, 0.85)
    rmouth = rn * rng.uniform(1.1, 1.6)
    z = np.linspace(0.0, H, 16)
    r = _smooth(z, [0.0, zb, zn, H], [rb, rm, rn, rmouth])
    z_neck = (zb + zn) / 2
    _walled_vessel(
        m,
        z,
        r,
        wall=0.005,
        floor=0.012,
        lip=rng.uniform(0.015, 0.025),
        outer_parts=lambda zi: "body" if zi < z_neck else "neck",
        rim="mouth",
        inside="inside",
        base="base",
    )


def build_knife(rng: np.random.Generator, m: PartMesh) -> None:
    lb, hb = rng.uniform(0.1, 0.2), rng.uniform(0.018, 0.045)
    lh, hh, th = rng.uniform(0.09, 0.13), rng.uniform(0.018, 0.026), rng.uniform(0.012, 0.02)
    tip = rng.uniform(0.025, 0.04)
    drop = rng.uniform(0.3, 0.7)
    x = np.concatenate([np.linspace(0, lb - tip, 14), np.linspace(lb - tip, lb, 8)[1:]])
    x0 = lb * rng.uniform(0.4, 0.7)
    f = np.clip((x - x0) / (lb - x0), 0, 1)
    y_tip = hb * (1 - drop)
    y_hi = hb - (hb - y_tip) * f**2
    y_lo = y_tip * f**1.5
    v, t, band = pr.slab(x, y_lo, y_hi, rng.uniform(0.0015, 0.003))
    tip_band = int(np.searchsorted(x, lb - tip - 1e-9))
    tags = np.where(band >= tip_band, 1, 0)
    m.add_tagged((v, t, tags), {0: "blade", 1: "tip"})
    yc = hb - hh / 2 if hb > hh else hb / 2
    bl = rng.uniform(0.006, 0.015)
    y_top, y_bot = max(hb, yc + hh / 2), min(0.0, yc - hh / 2)
    m.add(
        "bolster", pr.box((bl, (y_top - y_bot) * 1.04, th * 0.8), (-bl / 2, (y_top + y_bot) / 2, 0))
    )
    s = np.linspace(0, 1, 10)
    path = np.stack([-bl - lh * s, np.full_like(s, yc), np.zeros_like(s)], -1)
    radius = hh / 2 * (1 + 0.12 * np.sin(np.pi * s))
    m.add("handle", pr.tube(path, radius, binormal=(0, 0, 1), aspect=th / hh))


def build_scissors(rng: np.random.Generator, m: PartMesh) -> None:
    lb, wb, tip = rng.uniform(0.06, 0.11), rng.uniform(0.008, 0.014), rng.uniform(0.015, 0.025)
    rr, rt = rng.uniform(0.011, 0.017), rng.uniform(0.0025, 0.0035)
    ls, opening = rng.uniform(0.015, 0.035), rng.uniform(0.05, 0.5)
    thick = 0.002
    x = np.concatenate([np.linspace(0, lb - tip, 10), np.linspace(lb - tip, lb, 6)[1:]])
    y_hi = wb * (1 - x / lb) ** 0.7 + 0.0008
    tip_band = int(np.searchsorted(x, lb - tip - 1e-9))
    for sign in (1.0, -1.0):
        R = pr.rot_z(sign * opening / 2)
        mirror = np.array([1.0, sign, 1.0])
        dz = np.array([0.0, 0.0, sign * thick / 2])
        v, t, band = pr.slab(x, np.zeros_like(x), y_hi, thick)
        m.add_tagged(
            (v * mirror + dz, t, np.where(band >= tip_band, 1, 0)), {0: "blade", 1: "tip"}, R=R
        )
        ring_c = np.array([-ls - rr, sign * rr * 0.5, sign * thick / 2])
        shank = np.linspace([0.0, sign * wb * 0.4, sign * thick / 2], ring_c + [rr * 0.8, 0, 0], 6)
        m.add("ring", pr.tube(shank, rt), R=R)
        m.add("ring", pr.torus(rr, rt, ring_c, scale=(rng.uniform(1.0, 1.4), 1.0, 1.0)), R=R)
    m.add("pivot", pr.cylinder(0.004, thick * 3, (0, 0, 0), resolution=12))


# ---------------------------------------------------------------- furniture


def _hinged_box(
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


def _open_angle(rng: np.random.Generator, lo: float, hi: float, p_closed: float = 0.5) -> float:
    return 0.0 if rng.random() < p_closed else float(np.deg2rad(rng.uniform(lo, hi)))


def _legs(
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


def build_chair(rng: np.random.Generator, m: PartMesh) -> None:
    W, D = rng.uniform(0.4, 0.52), rng.uniform(0.4, 0.5)
    hs, ts = rng.uniform(0.42, 0.48), rng.uniform(0.03, 0.06)
    m.add("seat", pr.box((W, D, ts), (0, 0, hs - ts / 2)))
    inset = rng.uniform(0.02, 0.05)
    xy = np.array(
        [[sx * (W / 2 - inset), sy * (D / 2 - inset)] for sx in (-1, 1) for sy in (-1, 1)]
    )
    _legs(m, "leg", xy, hs - ts, 0.0, rng, max_side=0.045)
    tb, hb = rng.uniform(0.02, 0.04), rng.uniform(0.3, 0.5)
    tilt = np.deg2rad(rng.uniform(0, 15))
    pivot = np.array([0, D / 2 - tb / 2, hs])
    if rng.random() < 0.5:
        m.add(
            "back",
            pr.box((W * rng.uniform(0.85, 1.0), tb, hb), (0, pivot[1], hs + hb / 2)),
            R=pr.rot_x(-tilt),
            pivot=pivot,
        )
    else:
        for sx in (-1, 1):
            m.add(
                "back",
                pr.box((0.03, tb, hb), (sx * (W / 2 - 0.03), pivot[1], hs + hb / 2)),
                R=pr.rot_x(-tilt),
                pivot=pivot,
            )
        n = int(rng.integers(2, 5))
        for z in np.linspace(hs + hb * 0.35, hs + hb * 0.92, n):
            m.add(
                "back",
                pr.box((W - 0.06, tb * 0.7, hb * 0.12), (0, pivot[1], z)),
                R=pr.rot_x(-tilt),
                pivot=pivot,
            )
    if rng.random() < 0.4:
        ha = rng.uniform(0.18, 0.25)
        for sx in (-1, 1):
            x = sx * (W / 2 - 0.025)
            m.add("armrest", pr.box((0.05, D * 0.85, 0.03), (x, 0, hs + ha)))
            m.add("armrest", pr.box((0.03, 0.03, ha), (x, -D * 0.3, hs + ha / 2)))
    if rng.random() < 0.5:
        zs = rng.uniform(0.1, 0.2)
        for sx in (-1, 1):
            m.add("stretcher", pr.box((0.02, D - 2 * inset, 0.02), (sx * (W / 2 - inset), 0, zs)))


def build_table(rng: np.random.Generator, m: PartMesh) -> None:
    H, tt = rng.uniform(0.68, 0.78), rng.uniform(0.02, 0.05)
    if rng.random() < 0.3:
        R = rng.uniform(0.4, 0.6)
        m.add("top", pr.cylinder(R, tt, (0, 0, H - tt / 2), resolution=40))
        rp = rng.uniform(0.03, 0.06)
        m.add("leg", pr.cylinder(rp, H - tt, (0, 0, (H - tt) / 2), resolution=16))
        m.add("leg", pr.cylinder(R * rng.uniform(0.4, 0.6), 0.03, (0, 0, 0.015), resolution=32))
        return
    W = rng.uniform(0.8, 1.6)
    D = rng.uniform(0.5, min(0.9, W))
    m.add("top", pr.box((W, D, tt), (0, 0, H - tt / 2)))
    inset = rng.uniform(0.03, 0.08)
    xy = np.array(
        [[sx * (W / 2 - inset), sy * (D / 2 - inset)] for sx in (-1, 1) for sy in (-1, 1)]
    )
    _legs(m, "leg", xy, H - tt, 0.0, rng, max_side=0.07)
    if rng.random() < 0.7:
        ha = rng.uniform(0.06, 0.1)
        z = H - tt - ha / 2
        for sy in (-1, 1):
            m.add("apron", pr.box((W - 2 * inset, 0.02, ha), (0, sy * (D / 2 - inset), z)))
        for sx in (-1, 1):
            m.add("apron", pr.box((0.02, D - 2 * inset, ha), (sx * (W / 2 - inset), 0, z)))


def build_bed(rng: np.random.Generator, m: PartMesh) -> None:
    L, W = rng.uniform(1.9, 2.1), rng.uniform(0.9, 1.8)
    hl, hf, hm = rng.uniform(0.08, 0.15), rng.uniform(0.18, 0.3), rng.uniform(0.15, 0.25)
    m.add("frame", pr.box((W, L, hf), (0, 0, hl + hf / 2)))
    xy = np.array([[sx * (W / 2 - 0.05), sy * (L / 2 - 0.05)] for sx in (-1, 1) for sy in (-1, 1)])
    _legs(m, "leg", xy, hl, 0.0, rng, max_side=0.08)
    top = hl + hf
    m.add("mattress", pr.box((W * 0.97, L * 0.96, hm), (0, -L * 0.01, top + hm / 2)))
    n_pillows = 2 if W > 1.3 else 1
    for i in range(n_pillows):
        x = 0.0 if n_pillows == 1 else (i - 0.5) * W / 2
        m.add(
            "pillow",
            pr.ellipsoid(
                (min(0.33, W / 2 * 0.8), rng.uniform(0.15, 0.2), rng.uniform(0.05, 0.07)),
                (x, L / 2 - 0.3, top + hm + 0.03),
            ),
        )
    hh = rng.uniform(0.8, 1.2)
    th = rng.uniform(0.05, 0.08)
    m.add("headboard", pr.box((W * 1.02, th, hh), (0, L / 2 + th / 2, hh / 2)))
    if rng.random() < 0.4:
        hfoot = rng.uniform(0.4, 0.6)
        m.add("headboard", pr.box((W * 1.02, th, hfoot), (0, -L / 2 - th / 2, hfoot / 2)))


def build_door(rng: np.random.Generator, m: PartMesh) -> None:
    W, H, T = rng.uniform(0.78, 0.95), rng.uniform(1.95, 2.1), rng.uniform(0.035, 0.045)
    fw, fd = rng.uniform(0.05, 0.08), rng.uniform(0.1, 0.14)
    for sx in (-1, 1):
        m.add("frame", pr.box((fw, fd, H + fw), (sx * (W / 2 + fw / 2), 0, (H + fw) / 2)))
    m.add("frame", pr.box((W + 2 * fw, fd, fw), (0, 0, H + fw / 2)))
    angle = 0.0 if rng.random() < 0.4 else np.deg2rad(rng.uniform(5, 45))
    R, pivot = _hinged_box(
        m, (W - 0.006, T, H - 0.01), np.array([0, 0, H / 2 + 0.005]), -W / 2, angle, "panel"
    )
    if rng.random() < 0.5:
        rows = int(rng.integers(2, 4))
        ph = (H - 0.3) / rows - 0.08
        for i in range(rows):
            zc = 0.15 + (i + 0.5) * (H - 0.3) / rows
            for sy in (-1, 1):
                m.add(
                    "panel",
                    pr.box((W - 0.25, 0.008, ph), (0, sy * (T / 2 + 0.004), zc)),
                    R=R,
                    pivot=pivot,
                )
    zh, xh = rng.uniform(0.95, 1.05), W / 2 - rng.uniform(0.06, 0.08)
    lever = rng.random() < 0.6
    for sy in (-1, 1):
        y = sy * T / 2
        m.add(
            "handle",
            pr.cylinder(0.027, 0.012, (xh, y + sy * 0.006, zh), axis="y"),
            R=R,
            pivot=pivot,
        )
        if lever:
            m.add(
                "handle",
                pr.cylinder(0.009, 0.05, (xh, y + sy * 0.035, zh), axis="y"),
                R=R,
                pivot=pivot,
            )
            m.add(
                "handle",
                pr.box((0.12, 0.02, 0.018), (xh - 0.05, y + sy * 0.06, zh)),
                R=R,
                pivot=pivot,
            )
        else:
            m.add(
                "handle",
                pr.ellipsoid((0.028, 0.022, 0.028), (xh, y + sy * 0.045, zh)),
                R=R,
                pivot=pivot,
            )


def build_faucet(rng: np.random.Generator, m: PartMesh) -> None:
    rb, hbody = rng.uniform(0.025, 0.035), rng.uniform(0.08, 0.2)
    rbody = rng.uniform(0.014, 0.022)
    m.add("base", pr.cylinder(rb, 0.012, (0, 0, 0.006), resolution=24))
    m.add("body", pr.cylinder(rbody, hbody, (0, 0, 0.012 + hbody / 2), resolution=20))
    top = 0.012 + hbody
    rs, reach = rng.uniform(0.008, 0.012), rng.uniform(0.1, 0.18)
    if rng.random() < 0.5:  # swan neck over the top
        a = rng.uniform(0.12, 0.3) * np.pi
        path = pr.arc(
            (reach / 2, 0, top - rs),
            reach / 2,
            rng.uniform(0.06, 0.12),
            (1, 0, 0),
            (0, 0, 1),
            np.pi,
            a,
            n=20,
        )
    else:  # straight spout forward, slightly down
        s = np.linspace(0, 1, 8)[:, None]
        path = np.array([0.0, 0, top - 0.03]) + s * np.array([reach, 0, -rng.uniform(0.0, 0.03)])
    m.add("spout", pr.tube(path, rs))
    m.add("spout", pr.cylinder(rs * 1.25, 0.02, path[-1] + [0, 0, -0.006], resolution=16))
    if rng.random() < 0.5:  # single lever on top
        ll = rng.uniform(0.06, 0.1)
        lift = np.deg2rad(rng.uniform(0, 25))
        m.add("handle", pr.cylinder(rbody * 0.9, 0.02, (0, 0, top + 0.01), resolution=16))
        m.add(
            "handle",
            pr.box((ll, 0.014, 0.01), (-ll / 2, 0, top + 0.022)),
            R=pr.rot_y(lift),
            pivot=(0, 0, top + 0.022),
        )
    else:  # two cross knobs
        for sy in (-1, 1):
            c = np.array([0.0, sy * (rbody + 0.03), top - 0.04])
            m.add(
                "handle", pr.cylinder(0.007, 0.03, c - [0, sy * 0.015, 0], axis="y", resolution=10)
            )
            m.add("handle", pr.cylinder(0.012, 0.03, c, resolution=12))
            m.add("handle", pr.box((0.05, 0.008, 0.008), c + [0, 0, 0.012]))
            m.add("handle", pr.box((0.008, 0.05, 0.008), c + [0, 0, 0.012]))


# ---------------------------------------------------------------- electronics


def _key_grid(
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


def build_laptop(rng: np.random.Generator, m: PartMesh) -> None:
    W, D, tb = rng.uniform(0.3, 0.38), rng.uniform(0.2, 0.26), rng.uniform(0.014, 0.022)
    m.add("base", pr.box((W, D, tb), (0, 0, tb / 2)))
    rows = int(rng.integers(5, 7))
    _key_grid(
        m,
        "keyboard",
        (-W / 2 + 0.02, W / 2 - 0.02),
        (-D / 2 + D * 0.45, D / 2 - 0.015),
        tb,
        rows,
        0.0015,
        rng,
    )
    m.add(
        "touchpad",
        pr.box(
            (W * rng.uniform(0.28, 0.38), D * 0.25, 0.0012), (0, -D / 2 + D * 0.22, tb + 0.0006)
        ),
    )
    hl, tl = D * rng.uniform(0.9, 1.0), rng.uniform(0.005, 0.009)
    angle = np.deg2rad(rng.uniform(95, 130) - 90)
    pivot = np.array([0, D / 2, tb])
    R = pr.rot_x(-angle)
    m.add("lid", pr.box((W, tl, hl), (0, D / 2 - tl / 2, tb + hl / 2)), R=R, pivot=pivot)
    m.add(
        "screen",
        pr.box((W * 0.92, 0.001, hl * 0.84), (0, D / 2 - tl - 0.0005, tb + hl * 0.53)),
        R=R,
        pivot=pivot,
    )


def build_display(rng: np.random.Generator, m: PartMesh) -> None:
    W = rng.uniform(0.45, 0.7)
    H, T = W * rng.uniform(0.55, 0.65), rng.uniform(0.02, 0.045)
    fw, fd = rng.uniform(0.18, 0.28), rng.uniform(0.15, 0.22)
    if rng.random() < 0.5:
        m.add("foot", pr.box((fw, fd, 0.012), (0, 0.02, 0.006)))
    else:
        m.add("foot", pr.cylinder(fw / 2, 0.012, (0, 0.02, 0.006), resolution=32))
    hn, nw = rng.uniform(0.1, 0.2), rng.uniform(0.04, 0.07)
    m.add("stand", pr.box((nw, 0.025, hn), (0, 0.03, 0.012 + hn / 2)))
    z0 = 0.012 + hn - 0.04
    tilt = np.deg2rad(rng.uniform(0, 12))
    pivot = np.array([0, 0.0, z0 + 0.04])
    R = pr.rot_x(-tilt)
    m.add("frame", pr.box((W, T, H), (0, 0, z0 + H / 2)), R=R, pivot=pivot)
    if rng.random() < 0.5:
        m.add("frame", pr.box((W * 0.5, T, H * 0.5), (0, T, z0 + H * 0.45)), R=R, pivot=pivot)
    bezel = rng.uniform(0.008, 0.025)
    m.add(
        "screen",
        pr.box((W - 2 * bezel, 0.001, H - 2 * bezel), (0, -T / 2 - 0.0005, z0 + H / 2)),
        R=R,
        pivot=pivot,
    )


def build_earphone(rng: np.random.Generator, m: PartMesh) -> None:
    if rng.random() < 0.6:  # over-ear headphones standing on their cups
        rb = rng.uniform(0.075, 0.095)
        rc, tc = rng.uniform(0.035, 0.05), rng.uniform(0.02, 0.035)
        drop = rng.uniform(0.02, 0.05)
        zc = rc + drop + 0.01
        arc_pts = pr.arc(
            (0, 0, zc + drop),
            rb,
            rb * rng.uniform(0.9, 1.15),
            (1, 0, 0),
            (0, 0, 1),
            0.0,
            np.pi,
            n=24,
        )
        path = np.concatenate([[[rb, 0, zc + rc * 0.6]], arc_pts, [[-rb, 0, zc + rc * 0.6]]])
        m.add("headband", pr.tube(path, rng.uniform(0.005, 0.008), aspect=rng.uniform(2.0, 3.2)))
        for sx in (-1, 1):
            x = sx * rb
            m.add("shell", pr.cylinder(rc, tc, (x + sx * tc * 0.2, 0, zc), axis="x", resolution=24))
            xi = x - sx * (tc * 0.3 + rc * 0.25)
            m.add("cushion", pr.torus(rc * 0.72, rc * 0.28, (xi, 0, zc), axis="x", resolution=24))
            m.add("cushion", pr.cylinder(rc * 0.5, 0.004, (xi + sx * 0.004, 0, zc), axis="x"))
        return
    # neckband earphones lying flat: a U band, two cables, two buds
    rn = rng.uniform(0.06, 0.08)
    arms = rng.uniform(0.04, 0.08)
    u_arc = pr.arc(
        (0, 0, 0), rn, rn * rng.uniform(0.9, 1.2), (1, 0, 0), (0, 1, 0), np.pi, 2 * np.pi, n=20
    )
    left = np.array([[-rn, arms * s, 0] for s in np.linspace(1, 0.05, 5)])
    right = np.array([[rn, arms * s, 0] for s in np.linspace(0.05, 1, 5)])
    band = np.concatenate([left, u_arc[1:-1], right])
    m.add("headband", pr.tube(band, rng.uniform(0.005, 0.007), binormal=(0, 0, 1), aspect=0.8))
    lc = rng.uniform(0.08, 0.14)
    for sx in (-1, 1):
        start = np.array([sx * rn, arms, 0.0])
        bend = rng.uniform(-0.4, 0.4)
        s = np.linspace(0, 1, 8)[:, None]
        cable = (
            start
            + s * np.array([sx * bend * lc * 0.5, lc, 0])
            + np.sin(np.pi * s) * [sx * 0.02, 0, 0]
        )
        m.add("cable", pr.tube(cable, 0.0015, binormal=(0, 0, 1), resolution=6))
        tip = cable[-1]
        m.add("bud", pr.ellipsoid((0.011, 0.013, 0.01), tip + [0, 0.01, 0]))
        m.add("bud", pr.ellipsoid((0.007, 0.006, 0.007), tip + [sx * 0.006, 0.02, 0.0]))


def build_hat(rng: np.random.Generator, m: PartMesh) -> None:
    rc, t = rng.uniform(0.08, 0.1), 0.003
    if rng.random() < 0.5:  # brimmed hat: crown on a full brim
        hc, dome = rng.uniform(0.08, 0.13), rng.uniform(0.01, 0.03)
        taper = rng.uniform(0.85, 1.0)
        s = np.linspace(0, 1, 5)
        outer = [(rc, 0.0), (rc * taper, hc)] + [
            (rc * taper * np.cos(np.pi / 2 * si), hc + dome * np.sin(np.pi / 2 * si))
            for si in s[1:]
        ]
        inner = [(max(r - t, 0.0), z - t) for r, z in outer[::-1]]
        _lathe(m, outer + inner, ["crown"] * (len(outer) + len(inner) - 1), resolution=36)
        rb, droop = rc + rng.uniform(0.03, 0.09), rng.uniform(0.0, 0.025)
        _lathe(
            m,
            [
                (rc, 0.0),
                ((rc + rb) / 2, -droop * 0.3),
                (rb, -droop),
                (rb, -droop - t),
                (rc, -t),
                (rc, 0.0),
            ],
            ["brim"] * 5,
            resolution=40,
        )
    else:  # cap: a dome and a visor at the front
        hc = rng.uniform(0.08, 0.11)
        s = np.linspace(0, 1, 7)
        outer = [(rc * np.cos(np.pi / 2 * si) ** 0.8, hc * np.sin(np.pi / 2 * si)) for si in s]
        inner = [(max(r - t, 0.0), z - t) for r, z in outer[::-1]]
        v, tri, _ = pr.lathe(np.asarray(outer + inner), resolution=36, scale_xy=(1.0, 1.12))
        m.add("crown", (v, tri))
        length, width = rng.uniform(0.06, 0.09), rc * rng.uniform(1.5, 1.9)
        x = np.linspace(-width / 2, width / 2, 14)
        inner_edge = -np.sqrt(np.clip((rc * 1.12) ** 2 * (1 - (x / rc) ** 2), 0, None)) * 0.97
        outer_edge = inner_edge - length * np.sqrt(np.clip(1 - (2 * x / width) ** 2, 0.02, None))
        tilt = np.deg2rad(rng.uniform(0, 20))
        vis_v, vis_t, _ = pr.slab(x, outer_edge, inner_edge, t)
        m.add("brim", (vis_v, vis_t), R=pr.rot_x(tilt), pivot=(0, -rc, 0))
    if rng.random() < 0.4:
        m.add("button", pr.ellipsoid((0.008, 0.008, 0.005), (0, 0, m.z_max() + 0.002)))


def build_bag(rng: np.random.Generator, m: PartMesh) -> None:
    W, D, H = rng.uniform(0.28, 0.45), rng.uniform(0.1, 0.18), rng.uniform(0.22, 0.38)
    taper, bulge = rng.uniform(0.78, 1.0), rng.uniform(0.0, 0.25)
    z = np.linspace(0, H, 6)
    a = W / 2 * (1 - (1 - taper) * z / H)
    b = D / 2 * (1 + bulge * np.sin(np.pi * z / H))
    phi = np.linspace(0, 2 * np.pi, 28, endpoint=False)
    c, s = np.cos(phi), np.sin(phi)
    sx, sy = np.sign(c) * np.abs(c) ** 0.4, np.sign(s) * np.abs(s) ** 0.4  # rounded rectangle
    rings = np.stack([a[:, None] * sx, b[:, None] * sy, np.repeat(z[:, None], 28, 1)], -1)
    v, t, _ = pr.loft(rings, caps=True)
    m.add("body", (v, t))
    at = a[-1]
    zip_path = np.stack([np.linspace(-at * 0.85, at * 0.85, 8), np.zeros(8), np.full(8, H)], -1)
    m.add("zipper", pr.tube(zip_path, 0.006, binormal=(0, 0, 1), aspect=0.6))
    m.add("zipper", pr.box((0.012, 0.004, 0.03), (at * 0.6, -0.008, H - 0.01)))
    hw, hh, hr = at * rng.uniform(0.35, 0.6), rng.uniform(0.08, 0.15), rng.uniform(0.006, 0.01)
    for sy_ in (-1, 1):
        y = sy_ * b[-1] * 0.7
        path = pr.arc((0, y, H - 0.01), hw, hh, (1, 0, 0), (0, 0, 1), np.pi, 0.0, n=16)
        m.add("handle", pr.tube(path, hr))
    if rng.random() < 0.5:
        hs = rng.uniform(0.3, 0.5)
        path = pr.arc(
            (0, 0, H * 0.8), a[-2] + 0.01, hs + H * 0.2, (1, 0, 0), (0, 0, 1), np.pi, 0.0, n=24
        )
        m.add("strap", pr.tube(path, 0.004, aspect=rng.uniform(4, 6)))


# ---------------------------------------------------------------- appliances


def build_refrigerator(rng: np.random.Generator, m: PartMesh) -> None:
    W, D, H = rng.uniform(0.6, 0.85), rng.uniform(0.6, 0.75), rng.uniform(1.5, 1.9)
    wall, td = 0.04, rng.uniform(0.05, 0.08)
    m.add_tagged(
        pr.open_box((W, D, H), wall), {0: "cabinet", 1: "cabinet", 2: "inside", 3: "cabinet"}
    )
    for z in np.sort(rng.uniform(0.2, 0.9, int(rng.integers(2, 5)))) * H:
        m.add("inside", pr.box((W - 2 * wall, D - 2 * wall - 0.05, 0.01), (0, 0.025, z)))
    if rng.random() < 0.4:
        splits = [0.0, H]
    else:
        f = rng.uniform(0.3, 0.4)
        splits = [0.0, H * (1 - f), H] if rng.random() < 0.6 else [0.0, H * f, H]
    hinge = -W / 2 if rng.random() < 0.5 else W / 2
    for z0, z1 in zip(splits[:-1], splits[1:], strict=True):
        h = z1 - z0 - 0.01
        R, pivot = _hinged_box(
            m,
            (W, td, h),
            np.array([0, -D / 2 - td / 2, (z0 + z1) / 2]),
            hinge,
            _open_angle(rng, 20, 100),
            "door",
        )
        hx = -hinge * 0.85
        hlen = min(h * 0.6, rng.uniform(0.2, 0.5))
        y = -D / 2 - td - 0.03
        zc = z0 + h * (0.75 if z1 < H else 0.3) if len(splits) > 2 else z0 + h * 0.55
        m.add("handle", pr.box((0.025, 0.025, hlen), (hx, y, zc)), R=R, pivot=pivot)
        for dz in (-hlen / 2 + 0.02, hlen / 2 - 0.02):
            m.add(
                "handle", pr.box((0.015, 0.03, 0.015), (hx, y + 0.025, zc + dz)), R=R, pivot=pivot
            )


def build_microwave(rng: np.random.Generator, m: PartMesh) -> None:
    W, D, H = rng.uniform(0.44, 0.56), rng.uniform(0.32, 0.42), rng.uniform(0.25, 0.33)
    wall, z0 = 0.02, 0.01
    m.add_tagged(
        pr.open_box((W, D, H), wall, (0, 0, z0)),
        {0: "cabinet", 1: "top", 2: "inside", 3: "cabinet"},
    )
    for sx in (-1, 1):
        for sy in (-1, 1):
            m.add(
                "cabinet",
                pr.cylinder(0.012, z0, (sx * W * 0.4, sy * D * 0.4, z0 / 2), resolution=10),
            )
    m.add(
        "inside",
        pr.cylinder((D - 2 * wall) * 0.42, 0.006, (-W * 0.1, 0, z0 + wall + 0.003), resolution=32),
    )
    wp = W * rng.uniform(0.2, 0.28)
    y_front = -D / 2 - 0.01
    m.add("panel", pr.box((wp, 0.02, H), (W / 2 - wp / 2, y_front, z0 + H / 2)))
    dw = W - wp
    _hinged_box(
        m,
        (dw, 0.025, H - 0.004),
        np.array([-W / 2 + dw / 2, -D / 2 - 0.0125, z0 + H / 2]),
        -W / 2,
        _open_angle(rng, 20, 110),
        "door",
    )
    rows = int(rng.integers(3, 6))
    gx, gz = np.meshgrid(
        W / 2 - wp / 2 + np.array([-0.25, 0.25]) * wp, z0 + H * np.linspace(0.35, 0.8, rows)
    )
    centers = np.stack([gx.ravel(), np.full(gx.size, y_front - 0.014), gz.ravel()], -1)
    m.add("button", pr.boxes(centers, (wp * 0.35, 0.008, H * 0.06)))


def build_dishwasher(rng: np.random.Generator, m: PartMesh) -> None:
    W, D, H = rng.uniform(0.58, 0.62), rng.uniform(0.55, 0.62), rng.uniform(0.8, 0.87)
    wall, kick = 0.03, rng.uniform(0.08, 0.12)
    m.add_tagged(
        pr.open_box((W, D, H - kick), wall, (0, 0, kick)),
        {0: "cabinet", 1: "cabinet", 2: "inside", 3: "cabinet"},
    )
    m.add("cabinet", pr.box((W, D * 0.95, kick), (0, 0.02, kick / 2)))
    for z in (kick + 0.15, kick + (H - kick) * 0.55):
        m.add("inside", pr.box((W - 2 * wall - 0.02, D - 2 * wall - 0.06, 0.012), (0, 0.03, z)))
    td, hd = 0.05, H - kick - 0.005
    angle = _open_angle(rng, 20, 85)
    pivot = np.array([0, -D / 2, kick])
    R = pr.rot_x(angle)
    yd = -D / 2 - td / 2
    m.add("door", pr.box((W, td, hd), (0, yd, kick + hd / 2)), R=R, pivot=pivot)
    zh = kick + hd - rng.uniform(0.05, 0.09)
    m.add(
        "handle",
        pr.box((W * rng.uniform(0.4, 0.7), 0.02, 0.02), (0, yd - td / 2 - 0.03, zh)),
        R=R,
        pivot=pivot,
    )
    for sx in (-0.2, 0.2):
        m.add(
            "handle",
            pr.box((0.02, 0.03, 0.02), (sx * W, yd - td / 2 - 0.015, zh)),
            R=R,
            pivot=pivot,
        )
    n = int(rng.integers(3, 7))
    xs = np.linspace(-W * 0.35, W * 0.35, n)
    centers = np.stack([xs, np.full(n, yd), np.full(n, kick + hd + 0.004)], -1)
    m.add("button", pr.boxes(centers, (0.025, 0.02, 0.008)), R=R, pivot=pivot)


def build_storage_furniture(rng: np.random.Generator, m: PartMesh) -> None:
    W, D, H = rng.uniform(0.5, 1.2), rng.uniform(0.35, 0.55), rng.uniform(0.6, 1.8)
    wall = 0.02
    m.add_tagged(pr.open_box((W, D, H), wall), {0: "cabinet", 1: "top", 2: "inside", 3: "cabinet"})
    y_front = -D / 2
    if rng.random() < 0.5:  # drawers, one or two columns
        cols = 2 if W > 0.9 else 1
        rows = int(rng.integers(3, 7)) if H < 1.2 else int(rng.integers(4, 8))
        cw, rh = (W - 2 * wall) / cols, (H - 2 * wall) / rows
        for ci in range(cols):
            for ri in range(rows):
                cx = -W / 2 + wall + (ci + 0.5) * cw
                cz = wall + (ri + 0.5) * rh
                pull = rng.uniform(0.05, 0.3) * D if rng.random() < 0.25 else 0.0
                yf = y_front - 0.01 - pull
                m.add("drawer", pr.box((cw - 0.006, 0.02, rh - 0.006), (cx, yf, cz)))
                if pull > 0:
                    tray = pr.open_box((cw - 0.03, rh - 0.03, D - 0.06), 0.01)
                    m.add_tagged(
                        tray,
                        {0: "drawer", 1: "drawer", 2: "inside", 3: "drawer"},
                        R=pr.rot_x(-np.pi / 2),
                        t=(cx, yf + 0.01, cz),
                    )
                m.add(
                    "handle",
                    pr.box((min(0.12, cw * 0.4), 0.02, 0.015), (cx, yf - 0.02, cz + rh * 0.2)),
                )
        return
    for z in np.sort(rng.uniform(0.25, 0.8, int(rng.integers(1, 4)))) * H:
        m.add("inside", pr.box((W - 2 * wall, D - 2 * wall, 0.018), (0, 0, z)))
    n_doors = 2 if W > 0.7 else 1
    dw = W / n_doors
    for i in range(n_doors):
        hinge = -W / 2 if i == 0 else W / 2
        cx = -W / 2 + (i + 0.5) * dw
        R, pivot = _hinged_box(
            m,
            (dw - 0.004, 0.02, H - 0.004),
            np.array([cx, y_front - 0.01, H / 2]),
            hinge,
            _open_angle(rng, 20, 100),
            "door",
        )
        hx = cx + (dw / 2 - 0.05) * (1 if i == 0 else -1)
        m.add(
            "handle",
            pr.box((0.015, 0.02, min(0.15, H * 0.15)), (hx, y_front - 0.03, H * 0.55)),
            R=R,
            pivot=pivot,
        )


def build_trash_can(rng: np.random.Generator, m: PartMesh) -> None:
    H = rng.uniform(0.3, 0.6)
    rb = rng.uniform(0.1, 0.15)
    rt = rb * rng.uniform(1.0, 1.15)
    z = np.linspace(0, H, 4)
    _walled_vessel(
        m,
        z,
        rb + (rt - rb) * z / H,
        wall=0.004,
        floor=0.01,
        lip=0.0,
        outer_parts=lambda _: "body",
        rim="body",
        inside="inside",
        base="body",
    )
    if rng.random() < 0.8:
        angle = _open_angle(rng, 30, 100)
        pivot = np.array([0, rt, H])
        lid_v, lid_t, _ = pr.lathe(
            np.array(
                [
                    (0.0, H + 0.025),
                    (rt * 0.6, H + 0.02),
                    (rt + 0.008, H + 0.004),
                    (rt + 0.008, H - 0.01),
                    (0.0, H - 0.01),
                ]
            ),
            resolution=36,
        )
        m.add("lid", (lid_v, lid_t), R=pr.rot_x(-angle), pivot=pivot)
        m.add("body", pr.cylinder(0.008, 0.05, (0, rt + 0.01, H), axis="x", resolution=10))
    if rng.random() < 0.5:
        m.add("pedal", pr.box((rb * 0.8, 0.06, 0.015), (0, -rb - 0.025, 0.02)))


def build_keyboard(rng: np.random.Generator, m: PartMesh) -> None:
    W, D, T = rng.uniform(0.3, 0.46), rng.uniform(0.11, 0.16), rng.uniform(0.012, 0.025)
    tilt = np.deg2rad(rng.uniform(0, 7))
    R = pr.rot_x(tilt)
    m.add("base", pr.box((W, D, T), (0, 0, T / 2)), R=R, pivot=(0, -D / 2, 0))
    tmp = PartMesh(m.part_names)
    _key_grid(
        tmp,
        "key",
        (-W / 2 + 0.01, W / 2 - 0.01),
        (-D / 2 + 0.01, D / 2 - 0.01),
        T,
        int(rng.integers(5, 7)),
        rng.uniform(0.004, 0.008),
        rng,
    )
    v, t, _ = tmp.arrays()
    m.add("key", (v, t), R=R, pivot=(0, -D / 2, 0))


def build_clock(rng: np.random.Generator, m: PartMesh) -> None:
    R, T = rng.uniform(0.06, 0.14), rng.uniform(0.015, 0.04)
    feet = rng.uniform(0.01, 0.03)
    zc = R + feet
    if rng.random() < 0.7:
        m.add("rim", pr.cylinder(R, T, (0, 0, zc), axis="y", resolution=40))
        m.add(
            "rim", pr.torus(R, rng.uniform(0.006, 0.012), (0, -T / 2, zc), axis="y", resolution=40)
        )
        m.add(
            "face", pr.cylinder(R * 0.92, 0.001, (0, -T / 2 - 0.0005, zc), axis="y", resolution=40)
        )
    else:
        m.add("rim", pr.box((2 * R, T, 2 * R), (0, 0, zc)))
        m.add("face", pr.box((1.8 * R, 0.001, 1.8 * R), (0, -T / 2 - 0.0005, zc)))
    for length, width in ((0.55 * R, 0.008), (0.8 * R, 0.005)):
        a = rng.uniform(0, 2 * np.pi)
        c = np.array([0, -T / 2 - 0.003, zc])
        m.add(
            "hand", pr.box((width, 0.002, length), c + [0, 0, length / 2]), R=pr.rot_y(a), pivot=c
        )
    if rng.random() < 0.5:  # two block feet
        for sx in (-1, 1):
            m.add(
                "stand",
                pr.box((R * 0.25, T * 1.4, feet + 0.01), (sx * R * 0.5, 0, (feet + 0.01) / 2)),
            )
    else:  # two cone feet
        for sx in (-1, 1):
            m.add("stand", pr.cone(R * 0.14, feet + 0.03, (sx * R * 0.5, 0, 0), resolution=16))


# ---------------------------------------------------------------- source-set extras


def build_kettle(rng: np.random.Generator, m: PartMesh) -> None:
    R, H = rng.uniform(0.07, 0.1), rng.uniform(0.14, 0.22)
    r_top, r_lid = R * rng.uniform(0.55, 0.8), R * rng.uniform(0.35, 0.5)
    z = np.linspace(0.0, H, 8)
    r = _smooth(z, [0.0, H * 0.35, H], [R * 0.92, R, r_top])
    pts = [(0.0, 0.0), (r[0], 0.0)] + list(zip(r, z, strict=True)) + [(r_lid, H)]
    _lathe(m, pts, ["base"] + ["body"] * (len(pts) - 2), resolution=32)
    _lathe(m, [(r_lid, H), (r_lid * 0.9, H + 0.012), (0.0, H + 0.02)], ["lid", "lid"])
    m.add("lid", pr.ellipsoid((0.012, 0.012, 0.01), (0, 0, H + 0.025)))
    zs = H * rng.uniform(0.25, 0.4)
    start = np.array([float(np.interp(zs, z, r)) - 0.01, 0.0, zs])
    s = np.linspace(0, 1, 10)[:, None]
    reach, rise = rng.uniform(0.05, 0.09), rng.uniform(0.06, 0.12)
    path = start + s * np.array([reach, 0, 0]) + s**1.6 * np.array([0, 0, rise])
    m.add("spout", pr.tube(path, np.linspace(0.014, 0.007, 10)))
    if rng.random() < 0.5:  # arched handle over the lid
        path = pr.arc(
            (0, 0, H), r_top, rng.uniform(0.06, 0.1), (1, 0, 0), (0, 0, 1), np.pi, 0, n=18
        )
        m.add("handle", pr.tube(path, 0.008))
    else:  # side handle opposite the spout
        zc = H * 0.55
        path = pr.arc(
            (-float(np.interp(zc, z, r)) + 0.004, 0, zc),
            rng.uniform(0.03, 0.05),
            H * 0.3,
            (-1, 0, 0),
            (0, 0, 1),
            -np.pi / 2,
            np.pi / 2,
            n=16,
        )
        m.add("handle", pr.tube(path, 0.009, aspect=1.5))


def build_lamp(rng: np.random.Generator, m: PartMesh) -> None:
    rb, hp = rng.uniform(0.07, 0.12), rng.uniform(0.25, 0.55)
    m.add("base", pr.cylinder(rb, 0.025, (0, 0, 0.0125), resolution=32))
    m.add("pole", pr.cylinder(rng.uniform(0.006, 0.012), hp, (0, 0, 0.025 + hp / 2), resolution=12))
    rlo, rhi, hs = rng.uniform(0.1, 0.2), rng.uniform(0.05, 0.12), rng.uniform(0.12, 0.22)
    z0 = 0.025 + hp - hs * 0.6
    _lathe(
        m,
        [(rlo, z0), (rhi, z0 + hs), (rhi - 0.003, z0 + hs), (rlo - 0.003, z0)],
        ["shade"] * 3,
        resolution=36,
    )
    m.add("switch", pr.box((0.02, 0.012, 0.012), (rb * 0.6, 0, 0.031)))


def build_pan(rng: np.random.Generator, m: PartMesh) -> None:
    R, H = rng.uniform(0.1, 0.15), rng.uniform(0.035, 0.07)
    z = np.linspace(0.0, H, 5)
    r = R * (0.85 + 0.15 * z / H)
    _walled_vessel(
        m,
        z,
        r,
        wall=0.004,
        floor=0.005,
        lip=0.008,
        outer_parts=lambda _: "outside",
        rim="rim",
        inside="inside",
        base="outside",
        resolution=40,
    )
    lh = rng.uniform(0.16, 0.24)
    s = np.linspace(0, 1, 8)[:, None]
    path = np.array([R - 0.005, 0, H * 0.7]) + s * np.array([lh, 0, lh * rng.uniform(0.0, 0.2)])
    m.add("handle", pr.tube(path, 0.011, binormal=(0, 0, 1), aspect=0.6))


BUILDERS: dict[str, Builder] = {
    "mug": build_mug,
    "bottle": build_bottle,
    "bowl": build_bowl,
    "vase": build_vase,
    "knife": build_knife,
    "scissors": build_scissors,
    "chair": build_chair,
    "table": build_table,
    "bed": build_bed,
    "door": build_door,
    "faucet": build_faucet,
    "laptop": build_laptop,
    "display": build_display,
    "earphone": build_earphone,
    "hat": build_hat,
    "bag": build_bag,
    "refrigerator": build_refrigerator,
    "microwave": build_microwave,
    "dishwasher": build_dishwasher,
    "storage_furniture": build_storage_furniture,
    "trash_can": build_trash_can,
    "keyboard": build_keyboard,
    "clock": build_clock,
    "kettle": build_kettle,
    "lamp": build_lamp,
    "pan": build_pan,
}
"""category -> builder; the keys are :data:`afford_logs.data.shapes.SOURCE_CATEGORIES`."""
