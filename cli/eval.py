"""``afford-logs eval CKPT``: OpenAD's metrics (mIoU, Acc, mAcc) of a checkpoint on a split."""

from __future__ import annotations

import json

import click

from afford_logs.cli.common import handle_errors


@click.command("eval")
@click.argument("checkpoint", type=click.Path(dir_okay=False, path_type=str))
@click.option(
    "--data",
    "data",
    required=True,
    type=click.Path(file_okay=False, path_type=str),
    help="Dataset folder with the OpenAD pkl splits.",
)
@click.option(
    "--split", type=click.Choice(["train", "val", "test"]), default="test", show_default=True
)
@click.option(
    "--labels",
    "labels",
    default="seen",
    show_default=True,
    help="Query labels: seen (class names), synonyms (OpenAD's zero-shot words), "
    "held-out (names + IoU of the held-out classes) or a file of 19 labels.",
)
@click.option("--task", type=click.Choice(["full", "partial"]), default="full", show_default=True)
@click.option("--device", default="cpu", show_default=True)
@click.option(
    "--clip-checkpoint",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="CLIP checkpoint, for clip models queried with uncached labels.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@handle_errors
def eval_cmd(
    checkpoint: str,
    data: str,
    split: str,
    labels: str,
    task: str,
    device: str,
    clip_checkpoint: str | None,
    as_json: bool,
) -> None:
    """Evaluate CHECKPOINT on a split of --data: per-point argmax, counts over the split,
    IoU per class, mIoU over all 19 classes (none included), Acc and mAcc, as OpenAD does.
    A teacher checkpoint is evaluated on the part task.
    """
    from afford_logs.evaluate import evaluate_checkpoint, format_report

    report = evaluate_checkpoint(
        checkpoint=checkpoint,
        data=data,
        split=split,
        labels=labels,
        task=task,
        device=device,
        clip_checkpoint=clip_checkpoint,
    )
    click.echo(json.dumps(report, indent=2) if as_json else format_report(report))
