"""``afford-logs eval-recording OUT.mcap``: object and point scores of an infer output."""

from __future__ import annotations

import json

import click

from afford_logs.cli.common import finite_float, handle_errors

JSON_KEYS = ("precision", "recall", "mIoU", "Acc", "mAcc", "frames")


@click.command("eval-recording")
@click.argument("output", type=click.Path(path_type=str))
@click.option("--json", "as_json", is_flag=True, help="Print " + ", ".join(JSON_KEYS) + " as JSON.")
@click.option(
    "--iou",
    default=0.5,
    show_default=True,
    type=finite_float(0, 1, low_open=True),
    help="Point IoU for a predicted object to match a ground-truth object.",
)
@handle_errors
def eval_recording(output: str, as_json: bool, iou: float) -> None:
    """Score OUTPUT, an `afford-logs infer` output of a synthetic recording (one made by
    `afford-logs synth recording`, which carries per-pixel ground truth).

    Objects: precision and recall of predicted clusters matched to ground-truth objects by
    point IoU >= --iou. Points of matched objects: mIoU, Acc, mAcc over the 19 OpenAD classes
    (query labels mapped to them by name or synonym; `infer` without --labels queries all 19).
    """
    from afford_logs.evaluate_recording import evaluate_recording

    res = evaluate_recording(src=output, iou_threshold=iou)
    if as_json:
        click.echo(json.dumps({k: res[k] for k in JSON_KEYS}))
        return
    click.echo(
        f"frames {res['frames']}  objects: precision {res['precision']:.3f}  "
        f"recall {res['recall']:.3f}  (matched {res['tp']}, false {res['fp']}, missed {res['fn']})"
    )
    click.echo(
        f"points of matched objects ({res['points']}): mIoU {100 * res['mIoU']:.2f}  "
        f"Acc {100 * res['Acc']:.2f}  mAcc {100 * res['mAcc']:.2f}"
    )
    if res["classes_queried"] == 19:
        click.echo("labels: the 19 OpenAD classes (18 affordances + none)")
    else:
        mapped = ", ".join(f"{k} -> {v or 'no class'}" for k, v in res["label_classes"].items())
        click.echo(f"labels: {mapped}")
        click.echo(
            f"  (the infer run queried {res['classes_queried']} of the 19 classes: points of the "
            "others count as wrong; run infer without --labels for the all-class score)"
        )
    for name, value in res["per_class_iou"].items():
        click.echo(f"  IoU {name:<12}{100 * value:6.2f}")
