"""Builders of objects you pick up or put on a table: tableware, tools, electronics, wearables.

Frames: z up, front towards -y; ``make_shape`` re-centres the result and puts it on z = 0.
"""

from __future__ import annotations

import numpy as np

from afford_logs.data import primitives as pr
from afford_logs.data.categories import common
from afford_logs.data.primitives import PartMesh


def build_mug(rng: np.random.Generator, m: PartMesh) -> None:
    R, H = rng.uniform(0.035, 0.05), rng.uniform(0.08, 0.12)
    taper = rng.uniform(0.85, 1.12)
    z = np.linspace(0.0, H, 6)
    r = R * (1 + (taper - 1) * z / H)
    common.walled_vessel(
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
    common.lathe_parts(m, pts, parts, resolution=28)


def build_bowl(rng: np.random.Generator, m: PartMesh) -> None:
    R, H = rng.uniform(0.06, 0.11), rng.uniform(0.04, 0.08)
    rf, hf = R * rng.uniform(0.35, 0.55), rng.uniform(0.004, 0.01)
    p = rng.uniform(1.5, 2.5)
    s = np.linspace(0, 1, 9)
    z = np.concatenate([[0.0], hf + (H - hf) * s])
    r = np.concatenate([[rf], rf + (R - rf) * (1 - (1 - s) ** p)])
    common.walled_vessel(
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
    r = common.smooth(z, [0.0, zb, zn, H], [rb, rm, rn, rmouth])
    z_neck = (zb + zn) / 2
    common.walled_vessel(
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


def build_laptop(rng: np.random.Generator, m: PartMesh) -> None:
    W, D, tb = rng.uniform(0.3, 0.38), rng.uniform(0.2, 0.26), rng.uniform(0.014, 0.022)
    m.add("base", pr.box((W, D, tb), (0, 0, tb / 2)))
    rows = int(rng.integers(5, 7))
    speakers = rng.choice(["none", "sides", "top"], p=[0.3, 0.35, 0.35])
    margin_x = 0.05 if speakers == "sides" else 0.02
    y0, y1 = -D / 2 + D * 0.45, D / 2 - (0.04 if speakers == "top" else 0.015)
    common.key_grid(
        m, "keyboard", (-W / 2 + margin_x, W / 2 - margin_x), (y0, y1), tb, rows, 0.0015, rng
    )
    if speakers == "sides":  # grilles left and right of the keys
        for sx in (-1, 1):
            m.add(
                "speaker",
                pr.box(
                    (0.028, y1 - y0, 0.0008), (sx * (W / 2 - 0.024), (y0 + y1) / 2, tb + 0.0004)
                ),
            )
    elif speakers == "top":  # one grille between the keys and the hinge
        m.add(
            "speaker",
            pr.box((W * rng.uniform(0.6, 0.85), 0.012, 0.0008), (0, D / 2 - 0.022, tb + 0.0004)),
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
    if rng.random() < 0.4:  # a speaker bar hanging under the housing, flush with its front
        m.add(
            "speaker",
            pr.box((W * rng.uniform(0.5, 0.9), T * 0.8, 0.03), (0, -T * 0.1, z0 - 0.015)),
            R=R,
            pivot=pivot,
        )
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
        common.lathe_parts(
            m, outer + inner, ["crown"] * (len(outer) + len(inner) - 1), resolution=36
        )
        rb, droop = rc + rng.uniform(0.03, 0.09), rng.uniform(0.0, 0.025)
        common.lathe_parts(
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


def build_keyboard(rng: np.random.Generator, m: PartMesh) -> None:
    W, D, T = rng.uniform(0.3, 0.46), rng.uniform(0.11, 0.16), rng.uniform(0.012, 0.025)
    tilt = np.deg2rad(rng.uniform(0, 7))
    R = pr.rot_x(tilt)
    m.add("base", pr.box((W, D, T), (0, 0, T / 2)), R=R, pivot=(0, -D / 2, 0))
    tmp = PartMesh(m.part_names)
    common.key_grid(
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


def build_kettle(rng: np.random.Generator, m: PartMesh) -> None:
    R, H = rng.uniform(0.07, 0.1), rng.uniform(0.14, 0.22)
    r_top, r_lid = R * rng.uniform(0.55, 0.8), R * rng.uniform(0.35, 0.5)
    z = np.linspace(0.0, H, 8)
    r = common.smooth(z, [0.0, H * 0.35, H], [R * 0.92, R, r_top])
    pts = [(0.0, 0.0), (r[0], 0.0)] + list(zip(r, z, strict=True)) + [(r_lid, H)]
    common.lathe_parts(m, pts, ["base"] + ["body"] * (len(pts) - 2), resolution=32)
    common.lathe_parts(m, [(r_lid, H), (r_lid * 0.9, H + 0.012), (0.0, H + 0.02)], ["lid", "lid"])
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
    common.lathe_parts(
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
    common.walled_vessel(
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
