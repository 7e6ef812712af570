"""A picture of the procedural shapes: one shape per category, points coloured by affordance."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from afford_logs.data.shapes import CATEGORIES, SOURCE_CATEGORIES, make_shape, visible_surface
from afford_logs.errors import DatasetError, OutputError
from afford_logs.labels import AFFORDANCES, COLORS

_ELEV, _AZIM = 22.0, -62.0


def _view_direction() -> np.ndarray:
    """Unit vector from the object towards matplotlib's camera for (_ELEV, _AZIM)."""
    e, a = np.deg2rad(_ELEV), np.deg2rad(_AZIM)
    return np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])


def render_gallery(
    out: str | Path,
    *,
    seed: int = 0,
    points: int = 16000,
    categories: Sequence[str] = CATEGORIES,
    columns: int = 6,
    dpi: int = 110,
    force: bool = False,
) -> Path:
    """Draw one random shape of each category as a coloured point cloud into a PNG.

    Each panel samples ``points`` surface points and shows the ones visible from the drawing's
    three-quarter front view (hidden point removal, so the shapes read as solid), in the object
    frame with equal axes, coloured by the affordance of the part they lie on; a legend lists
    the labels. Written to a temporary file beside ``out`` and renamed when complete.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    out = Path(out)
    if out.suffix.lower() != ".png":
        raise OutputError(f"{out}: the gallery is a PNG, give a file name ending in .png")
    if out.exists() and not force:
        raise OutputError(f"{out}: exists; pass --force to replace it")
    unknown = [c for c in categories if c not in SOURCE_CATEGORIES]
    if unknown or not categories:
        raise DatasetError(
            f"unknown or no categories {unknown}: choose from {', '.join(SOURCE_CATEGORIES)}"
        )
    if not out.parent.is_dir():
        raise OutputError(f"{out}: folder {out.parent} does not exist; create it first")
    colors = np.asarray([COLORS[a] for a in AFFORDANCES], dtype=np.float64) / 255.0
    rows = -(-len(categories) // columns)
    fig = plt.figure(figsize=(columns * 2.6, rows * 2.6 + 1.2), dpi=dpi)
    used: set[int] = set()
    for k, category in enumerate(categories):
        rng = np.random.default_rng([seed, k])
        shape = make_shape(category, rng)
        center = (shape.vertices.min(axis=0) + shape.vertices.max(axis=0)) / 2
        eye = center + _view_direction() * float(np.linalg.norm(shape.extent)) * 2.0
        dense, tri, visible = visible_surface(shape, n_dense=points, rng=rng, viewpoint=eye)
        pts, label = dense[visible], shape.triangle_label[tri[visible]]
        used.update(np.unique(label).tolist())
        ax = fig.add_subplot(rows, columns, k + 1, projection="3d")
        order = np.argsort(label == AFFORDANCES.index("none"))[::-1]  # grey first, labels on top
        rgb = colors[label[order]]
        ax.scatter(
            *pts[order].T, c=rgb, s=2.2, linewidths=0.25, edgecolors=rgb * 0.6, depthshade=False
        )
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        ax.set_box_aspect(np.maximum(hi - lo, 1e-3))
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(lo[2], hi[2])
        ax.view_init(elev=_ELEV, azim=_AZIM)
        ax.set_axis_off()
        size = " x ".join(f"{v * 100:.0f}" for v in shape.extent)
        ax.set_title(f"{category.replace('_', ' ')}\n{size} cm", fontsize=9, pad=-4)
    handles = [
        Patch(facecolor=colors[i], edgecolor="0.3", label=AFFORDANCES[i])
        for i in range(len(AFFORDANCES))
        if i in used
    ]
    fig.legend(
        handles=handles, loc="lower center", ncol=min(10, len(handles)), fontsize=9, frameon=False
    )
    height = rows * 2.6 + 1.2  # inches: panels plus title and legend bands
    fig.suptitle(
        "afford-logs procedural shapes: one per category, coloured by affordance",
        fontsize=12,
        y=1 - 0.2 / height,
        va="top",
    )
    fig.subplots_adjust(
        left=0.01, right=0.99, top=1 - 0.8 / height, bottom=0.75 / height, wspace=0.02, hspace=0.12
    )
    tmp = out.with_name(f".{out.name}.tmp.png")
    try:
        fig.savefig(tmp, dpi=dpi)
        _shrink_png(tmp)
        tmp.replace(out)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return out


def _shrink_png(path: Path) -> None:
    """Re-save a PNG with a fixed palette (label colours, their edges and tints, greys).

    A fraction of the bytes, and unlike an adaptive palette it cannot merge two label colours.
    """
    from PIL import Image

    base = np.asarray([COLORS[a] for a in AFFORDANCES], dtype=np.float64)
    greys = np.repeat(np.linspace(0, 255, 48)[:, None], 3, axis=1)
    colours = np.concatenate([base, base * 0.6, base * 0.8, (base + 255) / 2, greys])
    palette = np.clip(np.round(colours), 0, 255).astype(np.uint8)
    flat = palette.ravel().tolist()
    pal = Image.new("P", (1, 1))
    pal.putpalette(flat + flat[:3] * (256 - len(palette)))
    with Image.open(path) as im:
        small = im.convert("RGB").quantize(palette=pal, dither=Image.Dither.NONE)
    small.save(path, format="PNG", optimize=True)
