"""``afford-logs train {teacher,student,baseline}``: train a model and write its checkpoint."""

from __future__ import annotations

from typing import Any

import click

from afford_logs.cli.common import (
    Decorator,
    checkpoint_path,
    choice_option,
    count_option,
    device_option,
    file_option,
    finite_float,
    handle_errors,
    seed_option,
    switch_option,
)
from afford_logs.data.datasets import AFFORDANCE_TASKS


def _weight_option(name: str, *, default: float, help: str) -> Decorator:
    """A KD loss weight: a number of at least 0, its default shown in --help."""
    return click.option(
        name,
        default=default,
        show_default=True,
        type=click.FloatRange(min=0.0),
        help=help,
    )


@click.command("train")
@click.argument("mode", type=click.Choice(["teacher", "student", "baseline"]))
@click.option(
    "--data",
    "data",
    required=True,
    multiple=True,
    metavar="DIR[:TASK]",
    help="Dataset folder with the OpenAD pkl splits (afford-logs synth dataset); repeat it "
    "to train on several together, each DIR:full or DIR:partial (default: --task).",
)
@file_option(
    "--out", required=True, help="Checkpoint to write (rewritten whenever the val mIoU improves)."
)
@count_option("--epochs", default=60)
@count_option("--batch", default=16, low=2)
@click.option(
    "--lr",
    default=1e-3,
    show_default=True,
    type=finite_float(0, low_open=True),
    help="Adam learning rate (weight decay 1e-4, x0.5 every 20 epochs).",
)
@choice_option(
    "--task",
    AFFORDANCE_TASKS,
    default="full",
    help="Full shapes or partial views (teacher: always the part task).",
)
@choice_option(
    "--backbone",
    ["student", "openad_pn2", "openkd_student"],
    default=None,
    help="Point backbone [student; baseline: openad_pn2].",
)
@choice_option(
    "--head",
    ["cosine", "tpc", "tpc_literal"],
    default="cosine",
    help="OpenAD cosine head or OpenKD text-point correlation (tpc_literal: the paper's "
    "sigmoid over every channel of w_ij P_j, slower).",
)
@click.option("--tpc/--no-tpc", "tpc", default=None, help="Shorthand for --head tpc / cosine.")
@click.option(
    "--kd/--no-kd",
    "kd",
    default=None,
    help="Knowledge distillation from --teacher [on when --teacher is given].",
)
@file_option("--teacher", help="Teacher checkpoint from `afford-logs train teacher`.")
@choice_option(
    "--text-encoder",
    ["minilm", "clip"],
    default="minilm",
    help="Frozen text encoder; the point features take its width.",
)
@file_option(
    "--clip-checkpoint", help="Local open_clip ViT-B-32 checkpoint (for --text-encoder clip)."
)
@device_option("cpu or cuda.")
@seed_option()
@count_option(
    "--max-steps", default=None, help="Stop after this many optimiser steps (smoke runs)."
)
@switch_option(
    "--augment",
    help="Object-frame augmentation: random yaw, tilt up to 5 degrees, scale 0.85-1.1, jitter.",
)
@switch_option(
    "--cache",
    help="Compute FPS orders, neighbourhoods and teacher targets once per cloud and keep them "
    "beside the dataset (.afford-cache/).",
)
@count_option(
    "--patience", default=None, help="Stop when the val mIoU has not improved for this many epochs."
)
@count_option("--att-points", default=128, help="KD: FPS anchors of the attention transfer.")
@_weight_option(
    "--w-att", default=0.9, help="KD: weight of the attention-transfer loss (OpenKD's 0.9)."
)
@_weight_option(
    "--w-geo", default=0.7, help="KD: weight of the geometry-transfer loss (OpenKD's 0.7)."
)
@choice_option(
    "--teacher-arch",
    ["wide", "pn2_ssg"],
    default="wide",
    help="train teacher: our wide backbone or the reference PointNet++ SSG (4x slower).",
)
@click.option(
    "--resume",
    is_flag=True,
    help="Continue from the state of the last finished epoch (OUT.last.pt beside --out).",
)
@click.option(
    "--init",
    metavar="CKPT|shipped",
    default=None,
    help="Start from the weights of this checkpoint (`shipped`: the model infer uses by "
    "default) to fine-tune it on --data; same network and text encoder. With --resume the "
    "run continues from its own state and --init is not read.",
)
@file_option("--log", help="JSON-lines log: one line of metrics and wall time per epoch.")
@handle_errors
def train(data: tuple[str, ...], tpc: bool | None, **options: Any) -> None:
    """Train MODE on the dataset in --data and write the best checkpoint (by val mIoU) to --out.

    \b
    teacher   PointNet++ part segmentation (needs part_*_data.pkl: synth dataset --task parts)
    student   our CPU backbone; add --teacher T.pt for KD, --tpc for text-point correlation
    baseline  OpenAD: openad_pn2 + cosine head, no KD
    \b
    Example:
      afford-logs train teacher --data parts/ --out teacher.pt
      afford-logs train student --data shapes/ --out student.pt --teacher teacher.pt --tpc
      afford-logs train student --data shapes/:full --data scans/:partial --out s.pt
      afford-logs train student --data my_crops/:partial --init shipped --lr 1e-4 --out mine.pt
    \b
    A stopped run continues with the same command and --resume. On several processes or
    GPUs: torchrun --nproc-per-node N -m afford_logs.train student --data ... (the batch is
    split over the processes; gloo on the CPU, nccl on CUDA).
    """
    from afford_logs.train import TrainConfig
    from afford_logs.train import train as run_train

    if tpc is not None:
        options["head"] = "tpc" if tpc else "cosine"
    # these options are train()'s own keyword arguments; the others are TrainConfig's fields
    keys = ("out", "teacher", "clip_checkpoint", "log", "resume", "init")
    run = {k: options.pop(k) for k in keys}
    if run["init"] is not None:
        run["init"] = checkpoint_path(run["init"])
    summary = run_train(TrainConfig(**options), data=list(data), **run)
    if summary["rank"] != 0:  # under torchrun, rank 0 speaks for the run
        return
    click.echo(
        f"wrote {summary['out']}: {summary['mode']}, {summary['params']:,} weights, "
        f"{summary['epochs_run']} epochs / {summary['steps']} steps in {summary['wall_s']:.0f} s, "
        f"best val mIoU {100 * summary['best_val_mIoU']:.2f}"
    )
