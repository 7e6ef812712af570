"""A picture of the procedural shapes: one shape per category, points coloured by affordance."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.atomic import atomic_output
from afford_logs.data.shapes import (
    CATEGORIES,
    HPR_RADIUS_FACTOR,
    SOURCE_CATEGORIES,
    make_shape,
    sample_full,
    visible_surface,
)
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

    out = _check_output(out, categories=categories, force=force)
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
        _draw_cloud(ax, pts, label, colors, size=2.2)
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
    _save_figure(fig, out, dpi=dpi)
    return out


def sample_category_clouds(
    *, seed: int, categories: Sequence[str], points: int = 2048
) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """Draw one shape per category and its full-shape sample, exactly as a dataset record.

    Shape ``k`` comes from ``default_rng([seed, k])`` through :func:`make_shape` and
    :func:`sample_full`, the steps of ``datasets.make_record``: with a dataset's seed the
    clouds are that dataset's first shapes, so pick a seed no training set used. Returns
    points (C, points, 3) float32 normalised and ground-truth class ids (C, points) int64.
    """
    clouds, labels = [], []
    for k, category in enumerate(categories):
        rng = np.random.default_rng([seed, k])
        sample = sample_full(make_shape(category, rng), n=points, rng=rng)
        clouds.append(sample["coordinate"])
        labels.append(sample["label"])
    return np.stack(clouds).astype(np.float32), np.stack(labels).astype(np.int64)


def shape_scores(pred: NDArray[np.int64], truth: NDArray[np.int64]) -> tuple[float, float]:
    """Return (point accuracy, mean IoU over the classes in truth or prediction) of one cloud."""
    n = len(AFFORDANCES)
    conf = np.bincount(truth * n + pred, minlength=n * n).reshape(n, n)  # (truth, pred)
    inter = np.diag(conf)
    union = conf.sum(axis=0) + conf.sum(axis=1) - inter
    present = union > 0
    return float(inter.sum() / conf.sum()), float(np.mean(inter[present] / union[present]))


def render_prediction_gallery(
    out: str | Path,
    *,
    predict: Callable[[NDArray[np.float32]], NDArray[np.int64]],
    seed: int = 0,
    categories: Sequence[str] = CATEGORIES,
    title: str = "",
    points: int = 2048,
    columns: int = 4,
    dpi: int = 110,
    force: bool = False,
) -> dict[str, Any]:
    """Draw ground truth next to a model's prediction for one shape per category into a PNG.

    ``predict`` maps normalised clouds (B, N, 3) to class ids (B, N) (indices into
    :data:`AFFORDANCES`); it is how a model comes in without this module importing torch.
    The clouds are full-shape samples of ``points`` points (:func:`sample_category_clouds`),
    the model's input as in the benchmark. Both panels of a pair show the same points from the
    same view, hidden ones removed (open3d's hidden point removal on the cloud); the
    prediction's title gives the point accuracy and the mean IoU over the classes present in
    either panel, computed on all ``points`` points. Returns {"out", "title", "shapes":
    {category: {"Acc", "mIoU"}}, "mean_Acc", "mean_mIoU"}.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import open3d as o3d
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    out = _check_output(out, categories=categories, force=force)
    clouds, truth = sample_category_clouds(seed=seed, categories=categories, points=points)
    pred = np.asarray(predict(clouds), dtype=np.int64)
    if pred.shape != truth.shape or pred.min() < 0 or pred.max() >= len(AFFORDANCES):
        raise ValueError(
            f"predict returned {pred.shape} ids in [{pred.min()}, {pred.max()}]: "
            f"need {truth.shape} class ids in [0, {len(AFFORDANCES)})"
        )
    colors = np.asarray([COLORS[a] for a in AFFORDANCES], dtype=np.float64) / 255.0
    columns = max(1, min(columns, len(categories)))
    rows = -(-len(categories) // columns)
    height = rows * 2.45 + 1.3  # inches: panels plus title and legend bands
    fig = plt.figure(figsize=(columns * 2 * 2.2, height), dpi=dpi)
    eye = _view_direction() * 3.0  # normalised clouds lie in the unit sphere around 0
    scores: dict[str, dict[str, float]] = {}
    for k, category in enumerate(categories):
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(clouds[k].astype(np.float64)))
        _, visible = cloud.hidden_point_removal(eye, 3.0 * HPR_RADIUS_FACTOR)
        seen = np.sort(np.asarray(visible, dtype=np.int64))
        acc, miou = shape_scores(pred[k], truth[k])
        scores[category] = {"Acc": acc, "mIoU": miou}
        name = category.replace("_", " ")
        for j, (ids, caption) in enumerate(
            (
                (truth[k], f"{name}\nground truth"),
                (pred[k], f"{name}\nprediction (acc {acc:.0%}, IoU {miou:.0%})"),
            )
        ):
            ax = fig.add_subplot(rows, 2 * columns, 2 * k + j + 1, projection="3d")
            _draw_cloud(ax, clouds[k][seen], ids[seen], colors, size=4.0)
            ax.set_title(caption, fontsize=9, pad=-4)
    used = np.union1d(np.unique(truth), np.unique(pred))
    handles = [Patch(facecolor=colors[i], edgecolor="0.3", label=AFFORDANCES[i]) for i in used]
    fig.legend(
        handles=handles, loc="lower center", ncol=min(10, len(handles)), fontsize=9, frameon=False
    )
    mean_acc = float(np.mean([v["Acc"] for v in scores.values()]))
    mean_miou = float(np.mean([v["mIoU"] for v in scores.values()]))
    heading = title or "ground truth | prediction, one shape per category"
    fig.suptitle(
        f"{heading}\nmean over the shapes: point accuracy {mean_acc:.1%}, per-shape IoU "
        f"{mean_miou:.1%}",
        fontsize=11,
        y=1 - 0.15 / height,
        va="top",
    )
    top, bottom = 1 - 0.85 / height, 0.6 / height
    fig.subplots_adjust(left=0.01, right=0.99, top=top, bottom=bottom, wspace=0.02, hspace=0.15)
    for c in range(1, columns):  # thin rules between the pairs
        x = 0.01 + 0.98 * c / columns
        fig.add_artist(Line2D([x, x], [bottom, top + 0.3 / height], color="0.8", linewidth=0.8))
    _save_figure(fig, out, dpi=dpi)
    return {
        "out": str(out),
        "title": heading,
        "shapes": scores,
        "mean_Acc": mean_acc,
        "mean_mIoU": mean_miou,
    }


def _check_output(out: str | Path, *, categories: Sequence[str], force: bool) -> Path:
    """Validate the PNG name and the categories before any drawing; return ``out`` as a Path."""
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
    return out


def _draw_cloud(
    ax: Any, pts: NDArray[np.floating], label: NDArray[np.int64], colors: NDArray, *, size: float
) -> None:
    """Scatter (N, 3) points coloured by class id on a 3D axis, in the drawing's fixed view."""
    order = np.argsort(label == AFFORDANCES.index("none"))[::-1]  # grey first, labels on top
    rgb = colors[label[order]]
    ax.scatter(
        *pts[order].T, c=rgb, s=size, linewidths=0.25, edgecolors=rgb * 0.6, depthshade=False
    )
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    ax.set_box_aspect(np.maximum(hi - lo, 1e-3))
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.view_init(elev=_ELEV, azim=_AZIM)
    ax.set_axis_off()


def _save_figure(fig: Any, out: Path, *, dpi: int) -> None:
    """Write the figure to a temporary PNG beside ``out``, shrink it, rename it to ``out``."""
    import matplotlib.pyplot as plt

    try:
        with atomic_output(out, force=True) as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")  # the temporary name has no .png suffix
            _shrink_png(tmp)
    finally:
        plt.close(fig)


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
