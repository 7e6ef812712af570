"""Benchmark the synthetic affordance benchmark: generation speed, visibility, learnability.

In one run, on this machine:

1. ``afford-logs synth dataset`` of N shapes (default 1000: full shape + 4 partial views of
   2048 points each) as a command-line process, with 1 and with 2 worker processes: wall
   clock and CPU seconds (user + system of the process tree, steadier on a shared machine).
2. Partial-view visibility: exact ray casting (the default) against open3d's
   ``hidden_point_removal`` on the same dense samples, two shapes per category: milliseconds
   per view, and HPR's precision / recall taking ray casting as the truth.
3. Learnability probe: label each test point with the label of the nearest training point of
   the same category (1-NN in normalised coordinates, category known). OpenAD-style mIoU over
   the 19 classes shows how consistently the parts carry their labels across random shapes.

    python benchmarks/bench_synth.py [--shapes 1000]
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def cpu_children() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def time_generation(out: Path, *, shapes: int, workers: int) -> tuple[float, float]:
    """Run ``afford-logs synth dataset``; return (wall s, CPU s)."""
    cmd = [
        sys.executable,
        "-m",
        "afford_logs.cli.main",
        "synth",
        "dataset",
        str(out),
        "--shapes",
        str(shapes),
        "--seed",
        "0",
        "--workers",
        str(workers),
        "--force",
    ]
    cpu0, t0 = cpu_children(), time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0, cpu_children() - cpu0


def compare_visibility() -> dict[str, float]:
    from afford_logs.data.shapes import CATEGORIES, make_shape, random_viewpoint, visible_surface

    warm = make_shape("mug", np.random.default_rng(0))  # open3d / embree start-up, not timed
    for method in ("raycast", "hpr"):
        visible_surface(warm, n_dense=8192, rng=np.random.default_rng(0), method=method)
    t_ray = t_hpr = 0.0
    tp = n_hpr = n_true = 0
    views = 0
    for k, category in enumerate(CATEGORIES):
        for j in range(2):
            rng = np.random.default_rng([42, k, j])
            shape = make_shape(category, rng)
            eye = random_viewpoint(shape, rng)
            seed = int(rng.integers(1 << 31))
            t0 = time.perf_counter()
            _, _, ray = visible_surface(
                shape, n_dense=8192, rng=np.random.default_rng(seed), viewpoint=eye
            )
            t1 = time.perf_counter()
            _, _, hpr = visible_surface(
                shape, n_dense=8192, rng=np.random.default_rng(seed), viewpoint=eye, method="hpr"
            )
            t2 = time.perf_counter()
            t_ray, t_hpr, views = t_ray + t1 - t0, t_hpr + t2 - t1, views + 1
            tp += len(np.intersect1d(ray, hpr))
            n_hpr, n_true = n_hpr + len(hpr), n_true + len(ray)
    return {
        "raycast_ms": 1000 * t_ray / views,
        "hpr_ms": 1000 * t_hpr / views,
        "hpr_precision": tp / n_hpr,
        "hpr_recall": tp / n_true,
    }


def probe(data: Path, task: str) -> tuple[float, dict[str, float]]:
    from afford_logs.data.datasets import load_split
    from afford_logs.geometry.sample import propagate_to_points
    from afford_logs.labels import AFFORDANCES

    train = load_split(data, split="train", task=task)
    test = load_split(data, split="test", task=task)
    cats_train, cats_test = np.asarray(train.categories), np.asarray(test.categories)
    conf = np.zeros((len(AFFORDANCES), len(AFFORDANCES)), np.int64)
    for category in sorted(set(cats_test)):
        ref_pts = train.points[cats_train == category][:, ::4].reshape(-1, 3)
        ref_lab = train.labels[cats_train == category][:, ::4].reshape(-1)
        query = test.points[cats_test == category].reshape(-1, 3)
        truth = test.labels[cats_test == category].reshape(-1)
        pred = propagate_to_points(query, ref_pts, ref_lab)
        np.add.at(conf, (truth, pred), 1)
    union = conf.sum(0) + conf.sum(1) - np.diag(conf)
    iou = np.diag(conf) / np.maximum(union, 1)
    return float(iou.mean()), {a: float(v) for a, v in zip(AFFORDANCES, iou, strict=True)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shapes", type=int, default=1000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "synth"
        print(f"== generation: {args.shapes} shapes, 2048 points, full + 4 partial views")
        for workers in (1, 2):
            wall, cpu = time_generation(out, shapes=args.shapes, workers=workers)
            print(
                f"workers {workers}: wall {wall:6.1f} s  cpu {cpu:6.1f} s  "
                f"({args.shapes / wall:5.1f} shapes/s wall)"
            )
        print("== partial-view visibility (2 shapes per category, 8192 dense points)")
        vis = compare_visibility()
        print(
            f"ray casting {vis['raycast_ms']:5.1f} ms/view, hidden_point_removal "
            f"{vis['hpr_ms']:5.1f} ms/view ({vis['hpr_ms'] / vis['raycast_ms']:.1f}x); "
            f"HPR precision {vis['hpr_precision']:.3f} recall {vis['hpr_recall']:.3f}"
        )
        print("== learnability probe: 1-NN label transfer within the category (mIoU, 19 classes)")
        for task in ("full", "partial"):
            miou, per = probe(out, task)
            worst = sorted(per.items(), key=lambda kv: kv[1])[:3]
            print(
                f"{task:8s} mIoU {100 * miou:5.1f}  lowest: "
                + ", ".join(f"{k} {100 * v:.1f}" for k, v in worst)
            )


if __name__ == "__main__":
    main()
