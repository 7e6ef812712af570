"""Builders of furniture, doors, fixtures and appliances (the large categories).

Frames: z up, front towards -y; ``make_shape`` re-centres the result and puts it on z = 0.
"""

from __future__ import annotations

import numpy as np

from afford_logs.data import primitives as pr
from afford_logs.data.categories import common
from afford_logs.data.primitives import PartMesh


def build_chair(rng: np.random.Generator, m: PartMesh) -> None:
    W, D = rng.uniform(0.4, 0.52), rng.uniform(0.4, 0.5)
    hs, ts = rng.uniform(0.42, 0.48), rng.uniform(0.03, 0.06)
    m.add("seat", pr.box((W, D, ts), (0, 0, hs - ts / 2)))
    inset = rng.uniform(0.02, 0.05)
    xy = np.array(
        [[sx * (W / 2 - inset), sy * (D / 2 - inset)] for sx in (-1, 1) for sy in (-1, 1)]
    )
    common.legs(m, "leg", xy, hs - ts, 0.0, rng, max_side=0.045)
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
    common.legs(m, "leg", xy, H - tt, 0.0, rng, max_side=0.07)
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
    common.legs(m, "leg", xy, hl, 0.0, rng, max_side=0.08)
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
    R, pivot = common.hinged_box(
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
    style = rng.choice(["lever", "knob", "bar"], p=[0.5, 0.25, 0.25])
    lever_len, bar_len = rng.uniform(0.12, 0.16), rng.uniform(0.3, 0.8)
    for sy in (-1, 1):
        y = sy * T / 2
        if style == "bar":  # a vertical pull bar on two standoffs
            m.add(
                "handle",
                pr.cylinder(0.014, bar_len, (xh, y + sy * 0.05, zh), resolution=14),
                R=R,
                pivot=pivot,
            )
            for dz in (-bar_len / 2 + 0.04, bar_len / 2 - 0.04):
                m.add(
                    "handle",
                    pr.cylinder(0.01, 0.05, (xh, y + sy * 0.025, zh + dz), axis="y"),
                    R=R,
                    pivot=pivot,
                )
            continue
        m.add(
            "handle",
            pr.cylinder(0.027, 0.012, (xh, y + sy * 0.006, zh), axis="y"),
            R=R,
            pivot=pivot,
        )
        if style == "lever":
            m.add(
                "handle",
                pr.cylinder(0.009, 0.05, (xh, y + sy * 0.035, zh), axis="y"),
                R=R,
                pivot=pivot,
            )
            m.add(
                "handle",
                pr.box((lever_len, 0.02, 0.018), (xh + 0.01 - lever_len / 2, y + sy * 0.06, zh)),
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
        R, pivot = common.hinged_box(
            m,
            (W, td, h),
            np.array([0, -D / 2 - td / 2, (z0 + z1) / 2]),
            hinge,
            common.open_angle(rng, 20, 100),
            "door",
        )
        hx = -hinge * 0.85
        hlen = min(h * 0.8, rng.uniform(0.25, 0.7))
        y = -D / 2 - td - 0.03
        zc = z0 + h * (0.75 if z1 < H else 0.3) if len(splits) > 2 else z0 + h * 0.55
        m.add("handle", pr.box((0.03, 0.03, hlen), (hx, y, zc)), R=R, pivot=pivot)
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
    common.hinged_box(
        m,
        (dw, 0.025, H - 0.004),
        np.array([-W / 2 + dw / 2, -D / 2 - 0.0125, z0 + H / 2]),
        -W / 2,
        common.open_angle(rng, 20, 110),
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
    angle = common.open_angle(rng, 20, 85)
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
                bar = min(rng.uniform(0.1, 0.3), cw * 0.6)
                m.add("handle", pr.box((bar, 0.025, 0.02), (cx, yf - 0.0225, cz + rh * 0.2)))
        return
    for z in np.sort(rng.uniform(0.25, 0.8, int(rng.integers(1, 4)))) * H:
        m.add("inside", pr.box((W - 2 * wall, D - 2 * wall, 0.018), (0, 0, z)))
    n_doors = 2 if W > 0.7 else 1
    dw = W / n_doors
    for i in range(n_doors):
        hinge = -W / 2 if i == 0 else W / 2
        cx = -W / 2 + (i + 0.5) * dw
        R, pivot = common.hinged_box(
            m,
            (dw - 0.004, 0.02, H - 0.004),
            np.array([cx, y_front - 0.01, H / 2]),
            hinge,
            common.open_angle(rng, 20, 100),
            "door",
        )
        hx = cx + (dw / 2 - 0.05) * (1 if i == 0 else -1)
        m.add(
            "handle",
            pr.box(
                (0.02, 0.025, min(rng.uniform(0.12, 0.35), H * 0.3)),
                (hx, y_front - 0.0325, H * 0.55),
            ),
            R=R,
            pivot=pivot,
        )


def build_trash_can(rng: np.random.Generator, m: PartMesh) -> None:
    H = rng.uniform(0.3, 0.6)
    rb = rng.uniform(0.1, 0.15)
    rt = rb * rng.uniform(1.0, 1.15)
    z = np.linspace(0, H, 4)
    common.walled_vessel(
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
        angle = common.open_angle(rng, 30, 100)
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
