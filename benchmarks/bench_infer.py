"""Benchmark ``infer`` end to end on a 100-frame 640x480 synthetic recording with 3 objects.

Renders the recording (realsense-ros ROS 1 bag, ground truth included), runs
``infer_recording`` on it and prints, from this one run: frames per second end to end (wall
clock and CPU), the rate after the first 10 frames (start-up and the pipeline filling left
out) beside the parallel ceiling of the moment (what 2 processes of a pure-Python loop get
done over 1, as bench_batch.py measures it: on a shared 2-core machine it moves from run to
run), the median milliseconds of each stage per frame and its share of the frame time,
objects per frame, and the object precision / recall and point mIoU / Acc / mAcc of
``eval-recording`` on the output, then the same run with the geometry on threads of one
process (``geometry_processes=0``) and the ratio of the two. The model is the shipped default
checkpoint (``--model`` for another).
Then, on ``--localize-frames`` frames of the same recording (evenly spaced), the median
milliseconds of afford-logs' localizer (the default, ``image``) and of an open3d reference
(voxel 1 cm + ``segment_plane`` + ``cluster_dbscan`` with open3d's customary values, as in
bench_localize.py), timed one after the other on each frame, and their ratio. The load
average is printed at the start and the end (the figures need a quiet machine).

    python benchmarks/bench_infer.py [--frames 100] [--seed 1] [--device cpu] [--model CKPT]
        [--localize-frames 20]
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

STEADY_SKIP = 10  # frames left out of the steady rate: the start-up and the pipeline filling


def _cpu_s() -> float:
    """CPU seconds of this process and of its children that have ended (infer's geometry
    workers count once :func:`close_pools` has stopped them)."""
    total = 0.0
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN):
        r = resource.getrusage(who)
        total += r.ru_utime + r.ru_stime
    return total


def _parallel_ceiling() -> float:
    """How much more a pure-Python loop gets done in 2 processes than in 1, now (bench_batch's
    measure): the most any pipeline on this machine can gain from its second core."""
    from bench_batch import _parallel_ceiling as ceiling  # benchmarks/ is the script's folder

    return ceiling()


def _model(path: str | None) -> tuple[Path | None, str]:
    """The checkpoint to time: the one given, else the shipped default."""
    from afford_logs.model.runtime import default_checkpoint_path

    if path is not None:
        return Path(path), path
    return None, f"shipped default ({default_checkpoint_path().name})"


def _localize_vs_open3d(src: Path, total: int, frames: int) -> tuple[float, float]:
    """Median ms of the default localizer and of the open3d reference on ``frames`` frames."""
    import numpy as np
    from bench_localize import open3d_reference  # benchmarks/ is the script's folder

    from afford_logs.geometry.deproject import deproject
    from afford_logs.geometry.localize import LocalizeConfig, PixelGrid, localize
    from afford_logs.io.bags import open_recording

    with open_recording(src) as rec:
        clouds = []
        for i, frame in enumerate(rec.depth_frames(stride=max(1, total // max(1, frames)))):
            if i >= frames:
                break
            pts, pix = deproject(frame.depth_m, frame.intrinsics)
            clouds.append((pts, PixelGrid(index=pix, shape=frame.depth_m.shape, ascending=True)))
    cfg = LocalizeConfig()
    localize(clouds[0][0], config=cfg, grid=clouds[0][1])  # warm-up: imports, caches
    open3d_reference(clouds[0][0])
    ours, ref = [], []
    for pts, grid in clouds:
        t = time.perf_counter()
        localize(pts, config=cfg, grid=grid)
        ours.append(time.perf_counter() - t)
        t = time.perf_counter()
        open3d_reference(pts)
        ref.append(time.perf_counter() - t)
    return 1e3 * float(np.median(ours)), 1e3 * float(np.median(ref))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--model", default=None, help="checkpoint (default: the shipped one)")
    ap.add_argument("--localize-frames", type=int, default=20)
    args = ap.parse_args()
    print(f"load average at the start: {os.getloadavg()[0]:.1f} ({os.cpu_count()} CPUs)")

    from afford_logs.data.scenes import synth_recording
    from afford_logs.evaluate_recording import evaluate_recording
    from afford_logs.geometry.workers import close_pools
    from afford_logs.infer import infer_recording

    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        t0 = time.perf_counter()
        src = tmp / "scene.bag"
        synth_recording(
            src, layout="realsense-ros1", frames=args.frames, objects=3, seed=args.seed,
            progress=False,
        )  # fmt: skip
        render_s = time.perf_counter() - t0
        model, model_name = _model(args.model)

        ceiling = _parallel_ceiling()
        done_at: list[float] = []
        cpu0, wall0 = _cpu_s(), time.perf_counter()
        summary = infer_recording(
            src=src,
            dst=tmp / "scene-afford.mcap",
            labels="grasp, contain, cut",
            model=model,
            device=args.device,
            progress=False,
            on_frame=lambda _: done_at.append(time.perf_counter()),
        )
        wall = time.perf_counter() - wall0
        close_pools()  # the geometry workers' CPU time counts once they have ended
        cpu = _cpu_s() - cpu0
        ev = evaluate_recording(src=tmp / "scene-afford.mcap")
        # the same run with the geometry on threads of this process (the pipeline before the
        # geometry workers), right after: side by side on the same machine state
        wall1 = time.perf_counter()
        threaded = infer_recording(
            src=src, dst=tmp / "scene-threads.mcap", labels="grasp, contain, cut", model=model,
            device=args.device, progress=False, geometry_processes=0,
        )  # fmt: skip
        threads_wall = time.perf_counter() - wall1
        ours_ms, ref_ms = _localize_vs_open3d(src, args.frames, args.localize_frames)

    counts = summary.objects_per_frame
    total_ms = sum(summary.median_ms.values())
    print(f"recording: {summary.frames} frames 640x480, 3 objects, seed {args.seed} "
          f"(rendered in {render_s:.1f} s); model: {model_name}; device {args.device}")  # fmt: skip
    print(f"infer end to end: {summary.frames / wall:.2f} frames/s wall ({wall:.1f} s), "
          f"{summary.frames / cpu:.2f} frames/s per CPU second ({cpu:.1f} s CPU), "
          "model load and text encoding included; CPU of every process, geometry workers "
          "included")  # fmt: skip
    print(f"the same with the geometry on threads (geometry_processes=0): "
          f"{threaded.frames / threads_wall:.2f} frames/s wall; workers / threads "
          f"{threads_wall / wall:.2f}x")  # fmt: skip
    skip = min(STEADY_SKIP, len(done_at) - 2)
    steady = (len(done_at) - 1 - skip) / (done_at[-1] - done_at[skip])
    print(f"after the first {skip} frames: {steady:.2f} frames/s; first frame out "
          f"{done_at[0] - wall0:.2f} s after the call (model load, first frame through every "
          f"stage); parallel ceiling of the moment: 2 processes do {ceiling:.2f}x the work of 1")  # fmt: skip
    print(f"objects per frame: min {min(counts)} median {sorted(counts)[len(counts) // 2]} "
          f"max {max(counts)}; object precision {ev['precision']:.3f} recall {ev['recall']:.3f}")  # fmt: skip
    print(f"points of matched objects: mIoU {100 * ev['mIoU']:.2f} Acc {100 * ev['Acc']:.2f} "
          f"mAcc {100 * ev['mAcc']:.2f} (eval-recording; meaningful with a trained model only)")  # fmt: skip
    print(f"{'stage':<12}{'median ms':>10}{'share':>8}  (deproject, localize, sample: in the "
          "geometry workers, two frames at a time; model and write: this process)")  # fmt: skip
    for stage, ms in summary.median_ms.items():
        print(f"{stage:<12}{ms:>10.1f}{100 * ms / total_ms:>7.1f}%")
    print(f"{'sum':<12}{total_ms:>10.1f}")
    print(
        f"localize ms: afford-logs {ours_ms:.1f}, open3d reference {ref_ms:.1f}, "
        f"ratio {ours_ms / ref_ms:.3f} (median of {args.localize_frames} frames, same frames)"
    )
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
