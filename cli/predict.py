"""``afford-logs predict CLOUD -o OUT``: the affordance model on one object point cloud."""

from __future__ import annotations

from typing import Any

import click

from afford_logs.cli.common import (
    clip_checkpoint_option,
    device_option,
    file_option,
    force_option,
    handle_errors,
    labels_option,
    model_option,
)


@click.command("predict")
@click.argument("cloud", type=click.Path(dir_okay=False, path_type=str))
@file_option(
    "-o",
    "--out",
    required=True,
    help="Output: .npz (label_ids, scores, labels) or .ply (coloured by label).",
)
@labels_option(
    "Free-text labels, comma-separated; 'none' is added when missing.",
    default="grasp, contain, cut, none",
)
@model_option("Checkpoint [the shipped default].")
@device_option()
@clip_checkpoint_option
@click.option(
    "--up",
    default="0,0,1",
    show_default=True,
    metavar="X,Y,Z",
    help="The cloud's up (away from what the object stands on), in its own frame; the "
    "cloud is turned z-up before the model, the frame it was trained in.",
)
@force_option("Overwrite OUT if it exists.")
@handle_errors
def predict(cloud: str, **options: Any) -> None:
    """Label every point of CLOUD (.ply, .pcd or .npy (N, 3); any size, any scale).

    The cloud is turned so that --up is z (a cloud in a camera's optical frame, y down: --up
    0,-1,0), sampled to 2048 points, normalised as in training, scored, and each input point
    takes the answer of its nearest sampled point. Prints the share of points per label.
    """
    from afford_logs.predict import predict_cloud_file

    # the options are predict_cloud_file's keyword arguments, by name
    summary = predict_cloud_file(src=cloud, **options)
    bad = summary["nonfinite"]
    note = f"; {bad} with a non-finite coordinate: label none, score 0" if bad else ""
    click.echo(f"wrote {summary['out']} ({summary['points']} points{note})")
    for label, share in summary["shares"].items():
        click.echo(f"  {label:<20} {100 * share:6.2f} %")
