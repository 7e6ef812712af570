"""Benchmark ``batch``: 8 recordings of 20 frames with 1 and 2 Ray workers and as 8 ``infer`` calls.

Renders the recordings (realsense-ros ROS 1 bags, 640x480, 2 objects), starts one local Ray
cluster with 2 CPUs, then times in this one run, side by side: ``run_batch`` with 1 worker,
``run_batch`` with 2 workers (each worker loads the model once and holds one thread), and 8
sequential ``infer_recording`` calls as 8 ``afford-logs infer`` runs make them (the model loaded
per call, torch with its default threads; the interpreter start-up of 8 separate commands is
not counted). Batch times include starting the workers and loading the model, not the cluster
start-up, which is printed on its own. Each actor gets a process Ray starts for it (about
0.6 s here, an empty actor as much), which is part of the worker's start-up. Prints the
machine load (``os.getloadavg()``) around each measurement, and before and after the batch
runs the parallel ceiling of the moment: how much
more a pure-Python loop gets done in 2 processes than in 1. On a quiet 2-core machine that is
about 2x; on a busy one with the kernel's autogroup scheduling (CPU shared per session, see
``/proc/sys/kernel/sched_autogroup_enabled``) it falls towards 1x, and no number of workers
started from one session can beat it.

    python benchmarks/bench_batch.py [--recordings 8] [--frames 20] [--objects 2] [--model CKPT]
        [--repeat 5] [--runtime auto|numpy|torch] [--long-frames 60]

The 1- and 2-worker runs alternate ``--repeat`` times (5) on the one cluster: each pair's
ratio is printed, and the table gives the median of each run's times (this machine's speed
drifts by tens of percent within a minute; one pair is at its mercy).

Goal (issue 14): 2 workers >= 1.6x the throughput of 1 worker on 2 cores. The wall times include
each worker's start-up (imports, loading the model, the first frame's warm-up), which N
workers pay side by side, once: with the torch model (``--runtime torch``) about 2-3 s, most
of it importing torch, a fifth of the 1-worker run with recordings of 20 frames; with the
numpy model (the default) a few tenths of a second. So it also prints the throughput after
start-up (each worker's recordings but its first) and the start-up itself (from the batch call
to each worker's first recording), from the manifest rows.

Then one recording of ``--long-frames`` (60) on 1 worker and on 2: the second worker, with no
recording of its own, is lent to the first and cuts and predicts frames it sends (what the
last recordings of a batch get once the other workers are free). The walls include both
workers' start-up.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

LABELS = "grasp, contain, cut"
SPIN_STEPS = 20_000_000


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _spin(_: int) -> float:
    t0 = time.perf_counter()
    x = 0
    for i in range(SPIN_STEPS):
        x += i
    return time.perf_counter() - t0


def _parallel_ceiling() -> float:
    """Throughput of 2 processes of a pure-Python loop over that of 1, measured now."""
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(2) as pool:
        one = pool.map(_spin, [0])[0]
        two = max(pool.map(_spin, [0, 1]))
    return 2 * one / two


def _one_long_recording(tmp: Path, args: argparse.Namespace) -> dict[int, list]:
    """One recording of ``--long-frames`` on 1 worker and on 2 (the second lent to the first
    as a helper), alternating ``--repeat`` times (at most 3): {workers: [(wall s, helped
    frames, the recording's own s), ...]}."""
    from afford_logs.batch import run_batch
    from afford_logs.data.scenes import synth_recording

    src = tmp / "long"
    src.mkdir()
    synth_recording(
        src / "long.bag", layout="realsense-ros1", frames=args.long_frames, objects=args.objects,
        seed=args.recordings, width=args.width, height=args.height, progress=False,
    )  # fmt: skip
    runs: dict[int, list] = {1: [], 2: []}
    for _ in range(max(1, min(args.repeat, 3))):
        for workers in (1, 2):
            out = tmp / f"long-out{workers}"
            shutil.rmtree(out, ignore_errors=True)
            summary = run_batch(
                sources=[src], out_dir=out, labels=LABELS, model=args.model, workers=workers,
                progress=False, runtime=args.runtime,
            )  # fmt: skip
            (row,) = summary.rows
            assert row.frames == args.long_frames, row
            runs[workers].append((summary.wall_s, row.helped_frames, row.seconds))
    return runs


def _steady(rows: list, began: float) -> tuple[float, float]:
    """(frames/s of each worker's recordings but its first, summed over workers; start-up s).

    A worker's first recording may still pay for what its start-up left (the first frame's
    warm-up), and it starts only once the worker is up; the others are what a fleet of long
    recordings sees. Start-up: the mean over workers of the time from ``began`` (the
    ``run_batch`` call, Unix s) to its first recording's start: creating the actor, importing
    what a recording needs and loading the model, which a worker does when it starts.
    """

    by_worker: dict[str, list] = {}
    for row in sorted(rows, key=lambda r: r.started):  # each worker's rows in its order
        by_worker.setdefault(row.worker, []).append(row)
    rate, startup = 0.0, []
    for runs in by_worker.values():
        startup.append(runs[0].started - began)
        rest = runs[1:]
        if rest:
            rate += sum(r.frames for r in rest) / sum(r.seconds for r in rest)
    return rate, statistics.mean(startup)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recordings", type=int, default=8)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--objects", type=int, default=2)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--model", default=None, help="checkpoint (default: the shipped one)")
    ap.add_argument("--repeat", type=int, default=5, help="pairs of 1- and 2-worker runs")
    ap.add_argument(
        "--long-frames", type=int, default=60,
        help="frames of the one recording run on 1 and on 2 workers (a helper); 0: skip",
    )  # fmt: skip
    ap.add_argument(
        "--runtime", default="auto", choices=("auto", "numpy", "torch"), help="the workers' model"
    )
    args = ap.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

    from afford_logs.batch import connect_ray, run_batch
    from afford_logs.data.scenes import synth_recording
    from afford_logs.infer import infer_recording

    print(f"{os.cpu_count()} CPUs, load {_load()} (1, 5, 15 min) at start")
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        src = tmp / "src"
        src.mkdir()
        for k in range(args.recordings):
            synth_recording(
                src / f"run{k:02d}.bag", layout="realsense-ros1", frames=args.frames,
                objects=args.objects, seed=k, width=args.width, height=args.height,
                progress=False,
            )  # fmt: skip
        frames = args.recordings * args.frames
        print(
            f"{args.recordings} recordings x {args.frames} frames, {args.width}x{args.height}, "
            f"{args.objects} objects; labels {LABELS}; --runtime {args.runtime}"
        )

        ceiling = [_parallel_ceiling()]
        print(f"parallel ceiling now: 2 processes do {ceiling[0]:.2f}x the work of 1")
        t0 = time.perf_counter()
        session = connect_ray(num_cpus=2)
        print(f"Ray start-up {time.perf_counter() - t0:.1f} s ({session.description})")
        runs: dict[str, list[float]] = {}
        loads: dict[str, str] = {}
        steady: dict[int, list[float]] = {1: [], 2: []}
        startup: dict[int, list[float]] = {1: [], 2: []}
        try:
            for _ in range(max(1, args.repeat)):
                for workers in (1, 2):
                    name = f"batch, {workers} worker{'s' if workers > 1 else ''}"
                    out = tmp / f"out{workers}"
                    shutil.rmtree(out, ignore_errors=True)
                    began = time.time()
                    summary = run_batch(
                        sources=[src], out_dir=out, labels=LABELS,
                        model=args.model, workers=workers, progress=False,
                        runtime=args.runtime,
                    )  # fmt: skip
                    assert not summary.failed and summary.frames == frames, summary.failed
                    runs.setdefault(name, []).append(summary.wall_s)
                    loads[name] = _load()
                    rate, first = _steady(summary.rows, began)
                    steady[workers].append(rate)
                    startup[workers].append(first)
            long_runs = _one_long_recording(tmp, args) if args.long_frames > 0 else {}
        finally:
            session.close()
        ceiling.append(_parallel_ceiling())

        pair_ratios = [
            a / b for a, b in zip(runs["batch, 1 worker"], runs["batch, 2 workers"], strict=True)
        ]
        walls = {name: statistics.median(times) for name, times in runs.items()}
        seq = f"{args.recordings} x infer"
        t0 = time.perf_counter()
        for rec in sorted(src.glob("*.bag")):
            s = infer_recording(
                src=rec, dst=tmp / f"{rec.stem}-infer.mcap", labels=LABELS, model=args.model,
                progress=False, runtime=args.runtime,
            )  # fmt: skip
            assert s.frames == args.frames
        walls[seq] = time.perf_counter() - t0
        loads[seq] = _load()

    one = walls["batch, 1 worker"]
    print()
    print(f"{'run':<18}{'wall s':>8}{'frames/s':>10}{'rec/min':>9}{'vs 1 worker':>13}  load after")
    for name, wall in walls.items():
        print(
            f"{name:<18}{wall:>8.1f}{frames / wall:>10.2f}{60 * args.recordings / wall:>9.2f}"
            f"{one / wall:>12.2f}x  {loads[name]}"
        )
    two = walls["batch, 2 workers"]
    print()
    for k, (a, b, r) in enumerate(
        zip(runs["batch, 1 worker"], runs["batch, 2 workers"], pair_ratios, strict=True), 1
    ):
        print(f"pair {k}: 1 worker {a:.1f} s, 2 workers {b:.1f} s: {r:.2f}x")
    print(
        f"2 workers / 1 worker throughput: {statistics.median(pair_ratios):.2f}x, the median of "
        f"the {len(pair_ratios)} pairs (goal >= 1.6x on 2 cores); the table: median walls"
    )
    print(f"parallel ceiling before / after the batch runs: {ceiling[0]:.2f}x / {ceiling[1]:.2f}x")
    if long_runs:
        alone = statistics.median(w for w, _, _ in long_runs[1])
        helped = statistics.median(w for w, _, _ in long_runs[2])
        own = [statistics.median(r for _, _, r in long_runs[k]) for k in (1, 2)]
        print(
            f"1 recording x {args.long_frames} frames (medians of {len(long_runs[1])}): 1 worker "
            f"{alone:.1f} s, 2 workers {helped:.1f} s ({alone / helped:.2f}x; the second helped "
            f"with {', '.join(str(h) for _, h, _ in long_runs[2])} frames); the recording "
            f"itself, after the workers' start-up: {own[0]:.1f} s and {own[1]:.1f} s "
            f"({own[0] / own[1]:.2f}x)"
        )
    print(f"2 workers / {args.recordings} sequential infer: {walls[seq] / two:.2f}x")
    print(
        f"after start-up (each worker's recordings but its first, frames / seconds of running "
        f"them; medians): 1 worker {statistics.median(steady[1]):.2f} frames/s, 2 workers "
        f"{statistics.median(steady[2]):.2f} frames/s, "
        f"{statistics.median(steady[2]) / statistics.median(steady[1]):.2f}x"
    )
    print(
        "start-up per worker (from the batch call to its first recording: the actor, imports, "
        f"model load; medians): 1 worker {statistics.median(startup[1]):.2f} s, 2 workers "
        f"{statistics.median(startup[2]):.2f} s"
    )
    print(f"load {_load()} at end")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
