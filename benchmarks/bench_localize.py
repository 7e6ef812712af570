"""Localizers side by side: object precision / recall on synthetic scenes, ms per frame, D435.

One run: synthetic recordings of ``--seeds`` scene seeds (2 frames of 640x480, 3 objects
each) go through ``infer_recording`` once per localizer (``image``, ``dbscan``; the same
model) and ``eval-recording`` scores the objects found (pixel IoU >= 0.5, one to one). On the
same frames, the median milliseconds of each localizer and of an open3d reference (voxel 1 cm
+ ``segment_plane`` + ``cluster_dbscan`` with open3d's customary values) are timed. Then the
real D435 frame (../shared/data/realsense, a backpack on a chair in a room corner; skipped
when absent): median ms of each localizer and what it finds (points, box extent, median
depth). The load average is printed at the start and the end.

    python benchmarks/bench_localize.py [--seeds 10] [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REAL_BAG = (
    Path(__file__).resolve().parents[1]
    / ".."
    / "shared"
    / "data"
    / "realsense"
    / "sdk_v3_d435_depth_color_640x480.bag"
)


def open3d_reference(points: np.ndarray) -> int:
    """voxel 1 cm, segment_plane, cluster_dbscan with open3d's customary values: clusters."""
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
    down = pcd.voxel_down_sample(0.01)
    _, inliers = down.segment_plane(distance_threshold=0.01, ransac_n=3, num_iterations=1000)
    rest = down.select_by_index(inliers, invert=True)
    labels = np.asarray(rest.cluster_dbscan(eps=0.02, min_points=10))
    return int(labels.max(initial=-1) + 1)


def median_ms(fn, repeats: int) -> float:
    fn()  # warm-up (imports, caches)
    runs = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - t)
    return 1e3 * float(np.median(runs))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()

    from afford_logs.data.scenes import synth_recording
    from afford_logs.evaluate_recording import evaluate_recording
    from afford_logs.geometry.deproject import deproject
    from afford_logs.geometry.localize import LocalizeConfig, Localizer, PixelGrid, localize
    from afford_logs.infer import infer_recording
    from afford_logs.io.bags import open_recording
    from afford_logs.model.predictor import load_predictor

    print(f"load average at the start: {os.getloadavg()[0]:.1f} ({os.cpu_count()} CPUs)")
    predictor = load_predictor()
    kinds = list(Localizer)
    counts = {k: [0, 0, 0] for k in kinds}  # tp, fp, fn
    times: dict[str, list[float]] = {k.value: [] for k in kinds} | {"open3d": []}
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        for seed in range(args.seeds):
            src = tmp / f"scene{seed}.bag"
            synth_recording(
                src, layout="realsense-ros1", frames=2, objects=3, seed=seed, progress=False
            )
            for kind in kinds:
                dst = tmp / f"scene{seed}-{kind.value}.mcap"
                infer_recording(
                    src=src, dst=dst, labels="grasp, contain, cut", predictor=predictor,
                    localize=LocalizeConfig(localizer=kind), progress=False,
                )  # fmt: skip
                ev = evaluate_recording(src=dst)
                for i, key in enumerate(("tp", "fp", "fn")):
                    counts[kind][i] += int(ev[key])
            with open_recording(src) as rec:
                for frame in rec.depth_frames():
                    pts, pix = deproject(frame.depth_m, frame.intrinsics)
                    grid = PixelGrid(index=pix, shape=frame.depth_m.shape, ascending=True)
                    for kind in kinds:
                        cfg = LocalizeConfig(localizer=kind)
                        times[kind.value].append(
                            median_ms(lambda c=cfg, p=pts, g=grid: localize(p, config=c, grid=g), 1)
                        )
                    times["open3d"].append(median_ms(lambda p=pts: open3d_reference(p), 1))

    frames = 2 * args.seeds
    print(f"synthetic scenes: {args.seeds} seeds x 2 frames 640x480, 3 objects each")
    print(f"{'localizer':<12}{'precision':>10}{'recall':>8}{'tp':>5}{'fp':>5}{'fn':>5}{'ms':>8}")
    for kind in kinds:
        tp, fp, fn = counts[kind]
        p = tp / (tp + fp) if tp + fp else 0.0
        r = tp / (tp + fn) if tp + fn else 0.0
        ms = float(np.median(times[kind.value]))
        print(f"{kind.value:<12}{p:>10.3f}{r:>8.3f}{tp:>5}{fp:>5}{fn:>5}{ms:>8.1f}")
    ref = float(np.median(times["open3d"]))
    ours = float(np.median(times[Localizer.IMAGE.value]))
    print(
        f"localize ms ({frames} frames, median): afford-logs {ours:.1f}, "
        f"open3d reference {ref:.1f}, ratio {ours / ref:.3f}"
    )

    if REAL_BAG.is_file():
        with open_recording(REAL_BAG) as rec:
            frame = next(iter(rec.depth_frames()))
        pts, pix = deproject(frame.depth_m, frame.intrinsics)
        grid = PixelGrid(index=pix, shape=frame.depth_m.shape, ascending=True)
        print(f"real D435 frame: {len(pts)} valid pixels, median of {args.repeats} runs")
        for kind in kinds:
            cfg = LocalizeConfig(localizer=kind)
            ms = median_ms(lambda c=cfg: localize(pts, config=c, grid=grid), args.repeats)
            loc = localize(pts, config=cfg, grid=grid)
            found = ", ".join(
                f"{len(o)} pts {float((pts[o].max(0) - pts[o].min(0)).max()):.2f} m wide "
                f"at z {float(np.median(pts[o, 2])):.2f} m"
                for o in loc.objects
            )
            print(f"  {kind.value:<8}{ms:>7.1f} ms  objects: {found or 'none'}")
    else:
        print(f"real D435 frame: {REAL_BAG.name} not present, skipped")
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
