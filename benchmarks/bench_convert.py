"""Benchmark ``afford-logs convert`` against ``rosbags-convert`` on the same recording.

Builds a 300-frame 640x480 synthetic realsense-ros1 recording (depth, colour, camera_info,
extrinsics, ground truth; frames rendered by :mod:`afford_logs.data.scenes`, a few distinct
views cycled so that rendering does not dominate), then times, in this run and on this input:

- ``afford-logs convert IN.bag -o OUT.mcap``: every message carried to ROS 2 plus one coloured
  PointCloud2 per frame (deprojection, colour lookup, packing, lz4 MCAP);
- ``rosbags-convert --src IN.bag --dst DIR``: the ROS 1 -> rosbag2 container conversion
  (byte-level re-serialisation, no point clouds).

Both run as command-line processes, start-up included, one after the other ``--repeat`` times
(3; this machine's speed drifts by tens of percent within a minute, and a single pair is at its
mercy). Prints each pair's times and ratio, then the median of each tool's times, frames per
second and the median of the pairs' ratios, wall clock and CPU (user + system; steadier on a
shared machine), and the machine's load average before and after (the ratio means little on
a busy machine).

    python benchmarks/bench_convert.py [--frames 300] [--distinct 10] [--repeat 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from itertools import cycle, islice
from pathlib import Path


def build_recording(path: Path, *, frames: int, distinct: int) -> float:
    """Write the synthetic recording; return the seconds it took."""
    from afford_logs.data.scenes import SceneConfig, render_frames
    from afford_logs.io.writers import write_recording

    t0 = time.perf_counter()
    base = list(render_frames(SceneConfig(frames=distinct, objects=3, seed=0)))

    def stream():
        for i, f in enumerate(islice(cycle(base), frames)):
            yield dataclasses.replace(
                f,
                index=i,
                stamp_ns=base[0].stamp_ns + i * 33_333_333,
                log_time_ns=i * 33_333_333,
            )

    write_recording(path, layout="realsense-ros1", frames=stream(), progress=False)
    return time.perf_counter() - t0


def timed(cmd: list[str]) -> tuple[float, float]:
    """Run ``cmd``; return (wall seconds, CPU seconds user + system of the child)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--distinct", type=int, default=10, help="distinct rendered views, cycled")
    parser.add_argument("--repeat", type=int, default=3, help="pairs of runs, alternating")
    args = parser.parse_args()
    bindir = Path(sys.executable).parent
    afford, rosbags = bindir / "afford-logs", bindir / "rosbags-convert"
    for exe in (afford, rosbags):
        if not exe.exists():
            sys.exit(f"{exe.name} not found beside {sys.executable}")
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench_convert_") as tmp:
        src = Path(tmp) / "synthetic_640x480.bag"
        build_s = build_recording(src, frames=args.frames, distinct=args.distinct)
        size_mb = src.stat().st_size / 1e6
        ours_dst, theirs_dst = Path(tmp) / "out.mcap", Path(tmp) / "rosbag2_out"
        pairs = []
        for _ in range(max(1, args.repeat)):
            ours = timed(
                [str(afford), "convert", str(src), "-o", str(ours_dst), "--quiet", "--force"]
            )
            shutil.rmtree(theirs_dst, ignore_errors=True)
            theirs = timed([str(rosbags), "--src", str(src), "--dst", str(theirs_dst)])
            pairs.append((ours, theirs))
        from afford_logs.io.bags import open_recording

        with open_recording(ours_dst) as rec:
            clouds = next(t.count for t in rec.topics if t.topic.endswith("/depth/points"))
        out_mb = ours_dst.stat().st_size / 1e6
        theirs_mb = sum(p.stat().st_size for p in theirs_dst.rglob("*") if p.is_file()) / 1e6
        shutil.rmtree(theirs_dst, ignore_errors=True)
    frames = args.frames
    print(
        f"input: {frames} frames 640x480 realsense-ros1 .bag, {size_mb:.0f} MB (built in {build_s:.1f} s)"
    )
    for k, ((ow, oc), (tw, tc)) in enumerate(pairs, 1):
        print(
            f"pair {k}: afford-logs {ow:.2f} s wall {oc:.2f} s CPU, rosbags-convert {tw:.2f} s wall "
            f"{tc:.2f} s CPU: ratio wall {ow / tw:.2f}, CPU {oc / tc:.2f}"
        )
    ours, ours_cpu = (statistics.median(p[0][i] for p in pairs) for i in (0, 1))
    theirs, theirs_cpu = (statistics.median(p[1][i] for p in pairs) for i in (0, 1))
    print(
        f"afford-logs convert : {ours:7.2f} s wall {frames / ours:6.1f} frames/s, {ours_cpu:6.2f} s CPU "
        f"({clouds} coloured PointCloud2 + all messages, {out_mb:.0f} MB MCAP; median of {len(pairs)})"
    )
    print(
        f"rosbags-convert     : {theirs:7.2f} s wall {frames / theirs:6.1f} frames/s, {theirs_cpu:6.2f} s CPU "
        f"(container only, {theirs_mb:.0f} MB rosbag2; median of {len(pairs)})"
    )
    wall_ratio = statistics.median(o[0] / t[0] for o, t in pairs)
    cpu_ratio = statistics.median(o[1] / t[1] for o, t in pairs)
    print(
        f"ratio afford-logs / rosbags-convert (median of the {len(pairs)} pairs): wall "
        f"{wall_ratio:.2f}, CPU {cpu_ratio:.2f}"
    )
    load_after = os.getloadavg()
    print(
        f"load average (1, 5, 15 min) on {os.cpu_count()} cores: before "
        f"{', '.join(f'{x:.2f}' for x in load_before)}; after {', '.join(f'{x:.2f}' for x in load_after)}"
    )


if __name__ == "__main__":
    main()
