"""Write docs/results/summary.json and print the table of the converged ablation.

    python docs/results/make_table.py            # run from the repository root

Every number comes from the files in ``docs/results/converged/``: ``<run>.jsonl`` (the training
log of ``afford-logs train --log``) and ``<run>.eval-<task>-<labels>.json`` (``afford-logs eval
--json``), made by ``docs/results/ablation.py``. ``summary.json`` is a list of rows
``{"row", "task", "kd", "tpc", "seed", "epochs", "steps", "stop", "seen_miou",
"synonyms_miou", "heldout_iou": {label: IoU}}`` (mIoU and IoU in %), one per run. The table
gives each row's mean over its seeds (and the seeds' spread when there are two).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
RUNS = HERE / "converged"
sys.path.insert(0, str(HERE))

import ablation  # noqa: E402  (the module beside this one)

ROW_NAMES = {
    ("cosine", False): "OpenAD head (no KD, no TPC)",
    ("cosine", True): "KD only",
    ("tpc", False): "TPC only",
    ("tpc", True): "KD + TPC",
    ("tpc_literal", True): "KD + TPC (paper's literal sigmoid)",
}


def _load(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.is_file() and path.stat().st_size else None


def _log(run: ablation.Run) -> list[dict]:
    path = RUNS / f"{run.name}.jsonl"
    if not path.is_file():
        return []
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


def _row_name(run: ablation.Run) -> str:
    if run.backbone == "openad_pn2":
        return "faithful OpenAD-PN2"
    name = ROW_NAMES[(run.head, run.kd)]
    extra = " ".join(run.extra)
    return f"{name} [{extra}]" if extra else name


def summary_row(run: ablation.Run) -> dict | None:
    """One row of summary.json, or None while the run has no evaluation yet."""
    evals = {
        labels: _load(RUNS / f"{run.name}.eval-{run.task}-{labels}.json")
        for labels in ("seen", "synonyms", "held-out")
    }
    if evals["seen"] is None:
        return None
    log = _log(run)
    epochs = len(log)
    best = max((r["epoch"] for r in log if r.get("best")), default=0)
    planned = 40
    for flag, value in zip(run.extra, run.extra[1:], strict=False):
        if flag == "--epochs":
            planned = int(value)
    stop = "epochs" if epochs >= planned else f"plateau (best epoch {best}, 10 epochs without gain)"
    held = evals["held-out"]
    return {
        "row": _row_name(run),
        "run": run.name,
        "task": run.task,
        "kd": run.kd,
        "tpc": run.head != "cosine",
        "seed": run.seed,
        "epochs": epochs,
        "best_epoch": best,
        "steps": log[-1]["steps"] if log else 0,
        "train_wall_s": log[-1]["wall_s"] if log else 0.0,
        "stop": stop,
        "seen_miou": round(100 * evals["seen"]["mIoU"], 2),
        "synonyms_miou": round(100 * evals["synonyms"]["mIoU"], 2) if evals["synonyms"] else None,
        "heldout_iou": (
            {
                c: round(100 * v, 2)
                for c, v in zip(held["held_out"]["classes"], held["held_out"]["iou"], strict=True)
            }
            if held
            else None
        ),
    }


def _mean(values: list[float]) -> str:
    m = sum(values) / len(values)
    if len(values) == 1:
        return f"{m:.2f}"
    return f"{m:.2f} ({min(values):.2f}-{max(values):.2f})"


def table(rows: list[dict]) -> list[str]:
    """Markdown lines: one line per (row, task), seeds averaged."""
    out = [
        "| row | task | seeds | epochs | steps (b16) | seen mIoU | synonyms mIoU "
        "| held-out IoU pourable / listen / stab |",
        "|---|---|---|---|---|---|---|---|",
    ]
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["row"], r["task"]), []).append(r)
    for (name, task), rs in groups.items():
        held = " / ".join(
            _mean([r["heldout_iou"][c] for r in rs if r["heldout_iou"]])
            for c in ("pourable", "listen", "stab")
        ) if all(r["heldout_iou"] for r in rs) else "-"  # fmt: skip
        syn = [r["synonyms_miou"] for r in rs if r["synonyms_miou"] is not None]
        out.append(
            f"| {name} | {task} | {len(rs)} | {', '.join(str(r['epochs']) for r in rs)} "
            f"| {', '.join(str(r['steps']) for r in rs)} | {_mean([r['seen_miou'] for r in rs])} "
            f"| {_mean(syn) if syn else '-'} | {held} |"
        )
    return out


def main() -> None:
    rows = [
        r for run in ablation.RUNS + ablation.INVESTIGATION if (r := summary_row(run)) is not None
    ]
    (HERE / "summary.json").write_text(json.dumps(rows, indent=1) + "\n")
    for line in table(rows):
        print(line)
    teacher = _load(RUNS / "teacher.eval-val.json")
    log = [json.loads(x) for x in (RUNS / "teacher.jsonl").read_text().splitlines()] if (
        RUNS / "teacher.jsonl"
    ).is_file() else []  # fmt: skip
    if teacher and log:
        best = max(log, key=lambda r: r["val_mIoU"])
        print(
            f"\nTeacher ({len(teacher['classes'])} part classes), val split: mIoU "
            f"{100 * teacher['mIoU']:.2f} (best epoch {best['epoch']} of {len(log)}, "
            f"{log[-1]['steps']} steps)."
        )


if __name__ == "__main__":
    main()
