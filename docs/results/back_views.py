"""Objects that face their user, seen from the front and from behind, per model, in one run.

    python docs/results/back_views.py MODEL.pt [MODEL.pt ...] [--names a,b] [--shapes 12]

For each of the categories of ``FRONT_VIEW_CATEGORIES`` (display, clock, laptop, fridge,
microwave, dishwasher, storage furniture): ``--shapes`` new shapes (generator seeds (99, i): no
training set is drawn from them), one D435 partial view of each from the front (within 60
degrees of it) and one from behind (within 60 degrees of the back), 10-60 degrees above, as
``synth dataset`` renders views. Every model labels the same views with the 19 OpenAD classes;
printed per category and view side: point accuracy and the share of the ``none`` points
labelled ``none``, and the mean over the categories. ``default`` is the shipped checkpoint.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

import afford_logs.data.views as views
from afford_logs.data.shapes import FRONT_VIEW_CATEGORIES, make_shape
from afford_logs.labels import AFFORDANCES
from afford_logs.model.predictor import load_predictor


def _side_views(side: str, shapes: int) -> dict[str, list[dict]]:
    """{category: [view, ...]}: one view per shape from ``side`` ("front" or "back")."""
    base = -np.pi / 2 if side == "front" else np.pi / 2  # the front is -y

    def direction(shape, rng, *, elevation_deg, any_side=False):
        center = (shape.vertices.min(axis=0) + shape.vertices.max(axis=0)) / 2
        radius = float(np.linalg.norm(shape.extent)) / 2
        az = base + np.deg2rad(rng.uniform(-60.0, 60.0))
        el = np.deg2rad(rng.uniform(*elevation_deg))
        d = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        return center, radius, d

    saved, views.view_direction = views.view_direction, direction
    try:
        out = {}
        for cat in FRONT_VIEW_CATEGORIES:
            out[cat] = []
            for i in range(shapes):
                shape = make_shape(cat, np.random.default_rng([99, i]))
                rng = np.random.default_rng([98, i])
                out[cat].append(views.sensor_partial(shape, n=2048, rng=rng))
        return out
    finally:
        views.view_direction = saved


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="+", help="checkpoints (or 'default')")
    ap.add_argument("--names", default=None, help="comma-separated row names")
    ap.add_argument("--shapes", type=int, default=12, help="shapes per category")
    args = ap.parse_args()
    names = args.names.split(",") if args.names else args.models
    labels = list(AFFORDANCES)
    none = labels.index("none")
    print(f"load average {os.getloadavg()[0]:.1f}; {args.shapes} shapes per category")
    data = {side: _side_views(side, args.shapes) for side in ("front", "back")}
    print(
        f"{'model':<12} {'category':<18} {'front Acc':>9} {'none ok':>8} {'back Acc':>9} {'none ok':>8}"
    )
    for name, path in zip(names, args.models, strict=True):
        predictor = load_predictor(None if path == "default" else path)
        means = []
        for cat in FRONT_VIEW_CATEGORIES:
            row = []
            for side in ("front", "back"):
                pts = np.stack([v["coordinate"] for v in data[side][cat]])
                gt = np.stack([v["label"] for v in data[side][cat]])
                pred = predictor.predict(pts, labels).argmax(-1)
                acc = float(np.mean(pred == gt))
                is_none = gt == none
                none_ok = float(np.mean(pred[is_none] == none)) if is_none.any() else float("nan")
                row += [acc, none_ok]
            means.append(row)
            print(f"{name:<12} {cat:<18} " + " ".join(f"{100 * v:>8.1f}" for v in row))
        m = np.nanmean(np.array(means), axis=0)
        print(f"{name:<12} {'mean':<18} " + " ".join(f"{100 * v:>8.1f}" for v in m))


if __name__ == "__main__":
    main()
