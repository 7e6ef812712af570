"""``afford-logs train {teacher,student,baseline}``: train a model and write its checkpoint."""

from __future__ import annotations

from typing import Any

import click

from afford_logs.cli.common import handle_errors


@click.command("train")
@click.argument("mode", type=click.Choice(["teacher", "student", "baseline"]))
@click.option(
    "--data",
    "data",
    required=True,
    type=click.Path(file_okay=False, path_type=str),
    help="Dataset folder with the OpenAD pkl splits (afford-logs synth dataset).",
)
@click.option(
    "--out",
    "out",
    required=True,
    type=click.Path(dir_okay=False, path_type=str),
    help="Checkpoint to write (rewritten whenever the val mIoU improves).",
)
@click.option("--epochs", default=60, show_default=True, type=click.IntRange(min=1))
@click.option("--batch", default=16, show_default=True, type=click.IntRange(min=2))
@click.option(
    "--lr",
    default=1e-3,
    show_default=True,
    type=float,
    help="Adam learning rate (weight decay 1e-4, x0.5 every 20 epochs).",
)
@click.option(
    "--task",
    type=click.Choice(["full", "partial"]),
    default="full",
    show_default=True,
    help="Full shapes or partial views (teacher: always the part task).",
)
@click.option(
    "--backbone",
    type=click.Choice(["student", "openad_pn2", "openkd_student"]),
    default=None,
    help="Point backbone [student; baseline: openad_pn2].",
)
@click.option(
    "--head",
    type=click.Choice(["cosine", "tpc"]),
    default="cosine",
    show_default=True,
    help="OpenAD cosine head or OpenKD text-point correlation.",
)
@click.option("--tpc/--no-tpc", "tpc", default=None, help="Shorthand for --head tpc / cosine.")
@click.option(
    "--kd/--no-kd",
    "kd",
    default=None,
    help="Knowledge distillation from --teacher [on when --teacher is given].",
)
@click.option(
    "--teacher",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="Teacher checkpoint from `afford-logs train teacher`.",
)
@click.option(
    "--text-encoder",
    type=click.Choice(["minilm", "clip"]),
    default="minilm",
    show_default=True,
    help="Frozen text encoder; the point features take its width.",
)
@click.option(
    "--clip-checkpoint",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="Local open_clip ViT-B-32 checkpoint (for --text-encoder clip).",
)
@click.option("--device", default="cpu", show_default=True, help="cpu or cuda.")
@click.option("--seed", default=0, show_default=True, type=int)
@click.option(
    "--max-steps",
    default=None,
    type=click.IntRange(min=1),
    help="Stop after this many optimiser steps (smoke runs).",
)
@click.option(
    "--log",
    "log",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="JSON-lines log: one line of metrics and wall time per epoch.",
)
@handle_errors
def train(
    data: str,
    out: str,
    teacher: str | None,
    clip_checkpoint: str | None,
    log: str | None,
    tpc: bool | None,
    **options: Any,
) -> None:
    """Train MODE on the dataset in --data and write the best checkpoint (by val mIoU) to --out.

    \b
    teacher   PointNet++ part segmentation (needs part_*_data.pkl: synth dataset --task parts)
    student   our CPU backbone; add --teacher T.pt for KD, --tpc for text-point correlation
    baseline  OpenAD: openad_pn2 + cosine head, no KD
    \b
    Example:
      afford-logs train teacher --data parts/ --out teacher.pt
      afford-logs train student --data shapes/ --out student.pt --teacher teacher.pt --tpc
    """
    from afford_logs.train import TrainConfig
    from afford_logs.train import train as run_train

    if tpc is not None:
        options["head"] = "tpc" if tpc else "cosine"
    cfg = TrainConfig(**options)  # the other options are TrainConfig's fields, by name
    summary = run_train(
        cfg, data=data, out=out, teacher=teacher, clip_checkpoint=clip_checkpoint, log=log
    )
    click.echo(
        f"wrote {summary['out']}: {summary['mode']}, {summary['params']:,} weights, "
        f"{summary['epochs_run']} epochs / {summary['steps']} steps in {summary['wall_s']:.0f} s, "
        f"best val mIoU {100 * summary['best_val_mIoU']:.2f}"
    )
