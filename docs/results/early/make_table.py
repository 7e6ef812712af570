"""Print the results table of docs/results.md from the run logs and eval JSON kept here.

    python docs/results/make_table.py            # run from the repository root

Every number comes from a file in docs/results/: ``<run>.jsonl`` (the training log written by
``afford-logs train --log``), ``<run>.eval-<labels>.json`` (``afford-logs eval --json``).
"""

from __future__ import annotations

import json
from pathlib import Path

HERE = Path(__file__).resolve().parent

# run name -> (row label, task, KD, TPC)
ROWS = [
    ("full_openad", "OpenAD head (no KD, no TPC)", "full", "", ""),
    ("full_kd", "KD only", "full", "x", ""),
    ("full_tpc", "TPC only", "full", "", "x"),
    ("full_kd_tpc", "KD + TPC", "full", "x", "x"),
    ("full_openad_long", "OpenAD head, 6 epochs (shipped)", "full", "", ""),
    ("full_openad_pn2", "faithful OpenAD-PN2", "full", "", ""),
    ("partial_openad", "OpenAD head (no KD, no TPC)", "partial", "", ""),
    ("partial_kd", "KD only", "partial", "x", ""),
    ("partial_tpc", "TPC only", "partial", "", "x"),
    ("partial_kd_tpc", "KD + TPC", "partial", "x", "x"),
    (
        "full_openad_long.partial",
        "OpenAD head, 6 epochs (shipped), trained on full",
        "partial",
        "",
        "",
    ),
]


def _load(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.is_file() and path.stat().st_size else None


def _train_log(run: str) -> tuple[int, float] | None:
    path = HERE / f"{run.split('.')[0]}.jsonl"
    if not path.is_file():
        return None
    lines = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
    if not lines:
        return None
    return lines[-1]["steps"], lines[-1]["wall_s"]  # both cumulative in the log


def _fmt(d: dict | None) -> str:
    if d is None:
        return "- | - | -"
    return f"{100 * d['mIoU']:.2f} | {100 * d['Acc']:.2f} | {100 * d['mAcc']:.2f}"


def main() -> None:
    print(
        "| row | test task | KD | TPC | steps (b16) | train wall s | seen mIoU | Acc | mAcc "
        "| synonyms mIoU | Acc | mAcc | held-out IoU pourable / listen / stab |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for run, label, task, kd, tpc in ROWS:
        base, _, eval_task = run.partition(".")
        suffix = f"-{eval_task}" if eval_task else ""
        if base == "full_openad_long":
            suffix = f"-{eval_task or 'full'}"
        seen = _load(HERE / f"{base}.eval{suffix}-seen.json")
        syn = _load(HERE / f"{base}.eval{suffix}-synonyms.json")
        held = _load(HERE / f"{base}.eval{suffix}-held-out.json")
        log = _train_log(run)
        if seen is None and log is None:
            continue
        steps, wall = log if log else (0, 0.0)
        ho = " / ".join(f"{100 * v:.2f}" for v in held["held_out"]["iou"]) if held else "-"
        print(
            f"| {label} | {task} | {kd} | {tpc} | {steps} | {wall:.0f} | {_fmt(seen)} "
            f"| {_fmt(syn)} | {ho} |"
        )
    teacher = _load(HERE / "teacher.eval-val.json")
    if teacher:
        steps, wall = _train_log("teacher") or (0, 0.0)
        print(
            f"\nTeacher (PointNet++ part segmentation, {len(teacher['classes'])} part classes), "
            f"val split: mIoU {100 * teacher['mIoU']:.2f}, Acc {100 * teacher['Acc']:.2f}, "
            f"mAcc {100 * teacher['mAcc']:.2f} ({steps} steps, {wall:.0f} s)."
        )


if __name__ == "__main__":
    main()
