"""Benchmark ``infer`` end to end on a 100-frame 640x480 synthetic recording with 3 objects.

Renders the recording (realsense-ros ROS 1 bag, ground truth included), runs
``infer_recording`` on it and prints, from this one run: frames per second end to end (wall
clock and CPU), the median milliseconds of each stage per frame and its share of the frame
time, objects per frame, and the object precision / recall and point mIoU / Acc / mAcc of
``eval-recording`` on the output. The model is the shipped default checkpoint (``--model`` for another).

    python benchmarks/bench_infer.py [--frames 100] [--seed 1] [--device cpu] [--model CKPT]
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _model(path: str | None) -> tuple[Path | None, str]:
    """The checkpoint to time: the one given, else the shipped default."""
    from afford_logs.model.predictor import default_checkpoint_path

    if path is not None:
        return Path(path), path
    return None, f"shipped default ({default_checkpoint_path().name})"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--model", default=None, help="checkpoint (default: the shipped one)")
    args = ap.parse_args()

    from afford_logs.data.scenes import synth_recording
    from afford_logs.evaluate_recording import evaluate_recording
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

        cpu0, wall0 = _cpu_s(), time.perf_counter()
        summary = infer_recording(
            src=src,
            dst=tmp / "scene-afford.mcap",
            labels="grasp, contain, cut",
            model=model,
            device=args.device,
            progress=False,
        )
        wall = time.perf_counter() - wall0
        cpu = _cpu_s() - cpu0
        ev = evaluate_recording(src=tmp / "scene-afford.mcap")

    counts = summary.objects_per_frame
    total_ms = sum(summary.median_ms.values())
    print(f"recording: {summary.frames} frames 640x480, 3 objects, seed {args.seed} "
          f"(rendered in {render_s:.1f} s); model: {model_name}; device {args.device}")  # fmt: skip
    print(f"infer end to end: {summary.frames / wall:.2f} frames/s wall ({wall:.1f} s), "
          f"{summary.frames / cpu:.2f} frames/s per CPU second ({cpu:.1f} s CPU), "
          "model load and text encoding included")  # fmt: skip
    print(f"objects per frame: min {min(counts)} median {sorted(counts)[len(counts) // 2]} "
          f"max {max(counts)}; object precision {ev['precision']:.3f} recall {ev['recall']:.3f}")  # fmt: skip
    print(f"points of matched objects: mIoU {100 * ev['mIoU']:.2f} Acc {100 * ev['Acc']:.2f} "
          f"mAcc {100 * ev['mAcc']:.2f} (eval-recording; meaningful with a trained model only)")  # fmt: skip
    print(f"{'stage':<12}{'median ms':>10}{'share':>8}")
    for stage, ms in summary.median_ms.items():
        print(f"{stage:<12}{ms:>10.1f}{100 * ms / total_ms:>7.1f}%")
    print(f"{'sum':<12}{total_ms:>10.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
