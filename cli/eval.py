"""``afford-logs eval CKPT``: OpenAD's metrics (mIoU, Acc, mAcc) of a checkpoint on a split."""

from __future__ import annotations

import json
from typing import Any

import click

from afford_logs.cli.common import (
    checkpoint_path,
    choice_option,
    clip_checkpoint_option,
    data_option,
    device_option,
    handle_errors,
    json_option,
)
from afford_logs.data.datasets import AFFORDANCE_TASKS, SPLITS


@click.command("eval")
@click.argument(
    "checkpoint", metavar="CKPT|shipped", type=click.Path(dir_okay=False, path_type=str)
)
@data_option("Dataset folder with the OpenAD pkl splits.")
@choice_option("--split", SPLITS, default="test")
@click.option(
    "--labels",
    default="seen",
    show_default=True,
    help="Query labels: seen (class names), synonyms (OpenAD's zero-shot words), "
    "held-out (names + IoU of the held-out classes) or a file of 19 labels.",
)
@choice_option("--task", AFFORDANCE_TASKS, default="full")
@device_option()
@clip_checkpoint_option
@json_option("Print the report as JSON.")
@handle_errors
def eval_cmd(as_json: bool, **options: Any) -> None:
    """Evaluate CKPT on a split of --data: per-point argmax, counts over the split,
    IoU per class, mIoU over all 19 classes (none included), Acc and mAcc, as OpenAD does.
    A teacher checkpoint is evaluated on the part task; `shipped` is the model infer uses by
    default.
    """
    from afford_logs.evaluate import evaluate_checkpoint, format_report

    options["checkpoint"] = checkpoint_path(options["checkpoint"])

    report = evaluate_checkpoint(**options)  # the options are its keyword arguments, by name
    click.echo(json.dumps(report, indent=2) if as_json else format_report(report))
