"""Benchmark scan-domain data and sensor partial views: how fast they are made on this machine.

In one run:

1. ``afford-logs synth dataset --task scan`` of N scenes x V views (default 12 x 4) as a
   command-line process with 1 and with 2 worker processes: wall clock, CPU seconds of the
   process tree (steadier on a shared machine), crops and records, and the records per hour
   that makes; the ratio of the two wall clocks.
2. Partial views of shapes: the noise-free ray-cast view (``sample_partial``) against the D435
   view (``sensor_partial``, what ``synth dataset`` writes), milliseconds per view over one
   shape per category, side by side.

The machine's load average is printed with each: on a shared machine it decides the numbers.

    python benchmarks/bench_scan.py [--scenes 12] [--views 4]
"""

from __future__ import annotations

import argparse
import json
import os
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


def load() -> str:
    return "load average " + " ".join(f"{x:.1f}" for x in os.getloadavg())


def time_scan(out: Path, *, scenes: int, views: int, workers: int) -> tuple[float, float, dict]:
    """Run ``afford-logs synth dataset --task scan``; return (wall s, CPU s, its summary)."""
    cmd = [
        sys.executable, "-m", "afford_logs.cli.main", "synth", "dataset", str(out),
        "--task", "scan", "--scenes", str(scenes), "--views", str(views),
        "--workers", str(workers), "--force",
    ]  # fmt: skip
    cpu0, t0 = cpu_children(), time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall, cpu = time.perf_counter() - t0, cpu_children() - cpu0
    return wall, cpu, json.loads((out / "synth_scan.json").read_text())


def time_partial_views() -> tuple[float, float]:
    """Milliseconds per view of sample_partial and sensor_partial, one shape per category."""
    from afford_logs.data.shapes import CATEGORIES, make_shape, sample_partial
    from afford_logs.data.views import sensor_partial

    shapes = [make_shape(c, np.random.default_rng([7, k])) for k, c in enumerate(CATEGORIES)]
    sensor_partial(shapes[0], rng=np.random.default_rng(0))  # imports, first-call set-up
    out = []
    for fn in (sample_partial, sensor_partial):
        t0 = time.perf_counter()
        for k, shape in enumerate(shapes):
            fn(shape, n=2048, rng=np.random.default_rng([8, k]))
        out.append(1000 * (time.perf_counter() - t0) / len(shapes))
    return out[0], out[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", type=int, default=12)
    parser.add_argument("--views", type=int, default=4)
    args = parser.parse_args()
    print(f"== scan crops: {args.scenes} scenes x {args.views} views, 640x480 ({load()})")
    walls = {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            wall, cpu, s = time_scan(
                Path(tmp) / f"w{workers}", scenes=args.scenes, views=args.views, workers=workers
            )
            walls[workers] = wall
            print(
                f"workers {workers}: wall {wall:6.1f} s  cpu {cpu:6.1f} s  crops {s['crops']}  "
                f"records {s['records']} ({3600 * s['records'] / wall:,.0f} records/hour wall)"
                f"  ({load()})"
            )
    print(f"2 workers / 1 worker wall: {walls[2] / walls[1]:.2f}")
    print(f"== partial views, one shape per category ({load()})")
    plain, sensor = time_partial_views()
    print(
        f"noise-free ray cast {plain:.1f} ms/view, D435 view {sensor:.1f} ms/view "
        f"({sensor / plain:.1f}x)  ({load()})"
    )


if __name__ == "__main__":
    main()
