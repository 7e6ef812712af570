"""Models on synthetic recordings of scene seeds no training data came from, in one run.

    python docs/results/recordings.py MODEL.pt [MODEL.pt ...] [--names a,b] [--seeds 7001-7005]
        [--frames 30] [--work runs/recordings]

For every seed: ``afford-logs synth recording`` (640x480, 3 objects, realsense-ros1), then
for every model ``afford-logs infer`` with its default labels (the 18 OpenAD affordances +
``none``) and the evaluation ``afford-logs eval-recording`` runs (over the 19 classes). Prints one row per model: object
precision and recall over all frames of all seeds, the point metrics of the matched objects
(eval-recording's mIoU over the classes present in the ground truth or the predictions,
Acc, mAcc) as the mean over the seeds, the same pooled over all seeds (the confusions summed:
a class counts once over the set, not as an IoU of 0 in every recording where a few stray
points name it; ``pool_reports``), and
the mIoU of each seed; writes the same as JSON (``--json-out``). ``default`` as a model is the shipped checkpoint. Scene seeds
of the scan-domain training data (``synth dataset --task scan``) are below 7000.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from afford_logs.evaluate_recording import evaluate_recording, pool_reports

AFFORD = [sys.executable, "-m", "afford_logs.cli.main"]


def _seeds(spec: str) -> list[int]:
    if "-" in spec:
        lo, hi = (int(x) for x in spec.split("-"))
        return list(range(lo, hi + 1))
    return [int(x) for x in spec.split(",")]


def _run(args: list[str], cwd: Path) -> str:
    done = subprocess.run(AFFORD + args, cwd=cwd, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"afford-logs {' '.join(args)} failed:\n{done.stderr[-2000:]}")
    return done.stdout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="+", help="checkpoints (or 'default')")
    ap.add_argument("--names", default=None, help="comma-separated row names")
    ap.add_argument("--seeds", default="7001-7005")
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--work", type=Path, default=Path("runs/recordings"))
    ap.add_argument("--json-out", type=Path, default=None)
    args = ap.parse_args()
    names = args.names.split(",") if args.names else [Path(m).stem for m in args.models]
    work = args.work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    seeds = _seeds(args.seeds)
    print(f"load average {os.getloadavg()[0]:.1f}; seeds {seeds}, {args.frames} frames each")
    results: dict[str, list[dict]] = {n: [] for n in names}
    for seed in seeds:
        rec = work / f"scene{seed}.bag"
        if not rec.is_file():
            _run(["synth", "recording", str(rec), "--frames", str(args.frames), "--objects", "3",
                  "--seed", str(seed)], work)  # fmt: skip
        for name, model in zip(names, args.models, strict=True):
            out = work / f"scene{seed}-{name}.mcap"
            t0 = time.perf_counter()
            model_args = [] if model == "default" else ["--model", str(Path(model).resolve())]
            _run(["infer", str(rec), "-o", str(out), "--force", "--quiet", *model_args], work)
            report = evaluate_recording(src=out)  # what eval-recording prints, with tp/fp/fn
            report.update(seed=seed, infer_s=round(time.perf_counter() - t0, 1))
            results[name].append(report)
            print(f"  seed {seed} {name}: mIoU {100 * report['mIoU']:.1f} "
                  f"Acc {100 * report['Acc']:.1f} P {report['precision']:.2f} "
                  f"R {report['recall']:.2f}", flush=True)  # fmt: skip
    print()
    print(
        "| model | object P | object R | mIoU | Acc | mAcc | pooled mIoU | pooled mAcc | mIoU per seed |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    summary = {}
    for name, reports in results.items():
        tp = sum(r["tp"] for r in reports)
        fp = sum(r["fp"] for r in reports)
        fn = sum(r["fn"] for r in reports)
        means = {k: sum(r[k] for r in reports) / len(reports) for k in ("mIoU", "Acc", "mAcc")}
        pooled = pool_reports(reports)
        row = {
            "precision": tp / (tp + fp) if tp + fp else 0.0,
            "recall": tp / (tp + fn) if tp + fn else 0.0,
            **means,
            "pooled": {k: pooled[k] for k in ("mIoU", "Acc", "mAcc", "per_class_iou")},
            "per_seed_mIoU": {r["seed"]: r["mIoU"] for r in reports},
        }
        summary[name] = row
        per_seed = " / ".join(f"{100 * r['mIoU']:.1f}" for r in reports)
        print(f"| {name} | {row['precision']:.3f} | {row['recall']:.3f} | "
              f"{100 * row['mIoU']:.2f} | {100 * row['Acc']:.2f} | {100 * row['mAcc']:.2f} | "
              f"{100 * pooled['mIoU']:.2f} | {100 * pooled['mAcc']:.2f} | {per_seed} |")  # fmt: skip
    if args.json_out:
        args.json_out.write_text(json.dumps(summary, indent=1) + "\n")


if __name__ == "__main__":
    main()
