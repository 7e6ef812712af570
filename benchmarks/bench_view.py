"""`view --save` against `infer` on the same 100-frame 640x480 synthetic recording.

Renders a synthetic RealSense recording (3 objects), runs `infer` on it (timed), then `view
--save` on infer's output (timed), and prints both side by side with the frame rates. The
issue's bar: viewing an output takes less time than producing it.

    .venv/bin/python benchmarks/bench_view.py [--frames 100] [--labels "grasp, contain, pour"]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")


def _model(path: str | None) -> tuple[Path | None, str]:
    """The checkpoint to time: the one given, else the shipped default."""
    if path is not None:
        return Path(path), path
    return None, "shipped default"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--objects", type=int, default=3)
    parser.add_argument("--labels", default="grasp, contain, pour")
    parser.add_argument("--layout", default="realsense-ros1")
    parser.add_argument("--model", default=None, help="checkpoint (default: the shipped one)")
    args = parser.parse_args()

    from afford_logs.data.scenes import synth_recording
    from afford_logs.infer import infer_recording
    from afford_logs.viz.logger import RerunLogger  # noqa: F401 - import everything up front
    from afford_logs.viz.view import view_recording

    with tempfile.TemporaryDirectory(prefix="bench-view-") as tmp:
        d = Path(tmp)
        rec = d / "synthetic.bag"
        t0 = time.perf_counter()
        synth_recording(
            rec, layout=args.layout, frames=args.frames, objects=args.objects, seed=0,
            progress=False,
        )  # fmt: skip
        t_synth = time.perf_counter() - t0

        model, model_note = _model(args.model)
        out = d / "synthetic-afford.mcap"
        t0 = time.perf_counter()
        infer_recording(src=rec, dst=out, labels=args.labels, model=model, progress=False)
        t_infer = time.perf_counter() - t0
        print(f"infer: {t_infer:.2f} s", flush=True)

        rrd = d / "synthetic-afford.rrd"
        t0 = time.perf_counter()
        summary = view_recording(src=out, save=rrd, progress=False)
        t_view = time.perf_counter() - t0

        n = summary["frames"]
        mcap_mb = out.stat().st_size / 1e6
        rrd_mb = rrd.stat().st_size / 1e6
    print(
        f"recording: {args.frames} frames 640x480, {args.objects} objects, layout "
        f"{args.layout} (rendered in {t_synth:.1f} s); labels: {args.labels}; model: {model_note}"
    )
    print(f"{'step':<24}{'seconds':>10}{'frames/s':>12}{'output MB':>12}")
    print(f"{'infer':<24}{t_infer:>10.2f}{args.frames / t_infer:>12.2f}{mcap_mb:>12.1f}")
    print(f"{'view --save':<24}{t_view:>10.2f}{n / t_view:>12.2f}{rrd_mb:>12.1f}")
    print(
        f"view / infer time: {t_view / t_infer:.3f} "
        f"({'view is faster' if t_view < t_infer else 'view is SLOWER'}; {n} frames viewed)"
    )


if __name__ == "__main__":
    main()
