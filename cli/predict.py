"""``afford-logs predict CLOUD -o OUT``: the affordance model on one object point cloud."""

from __future__ import annotations

import click

from afford_logs.cli.common import handle_errors


@click.command("predict")
@click.argument("cloud", type=click.Path(dir_okay=False, path_type=str))
@click.option(
    "-o",
    "--out",
    "out",
    required=True,
    type=click.Path(dir_okay=False, path_type=str),
    help="Output: .npz (label_ids, scores, labels) or .ply (coloured by label).",
)
@click.option(
    "--labels",
    default="grasp, contain, cut, none",
    show_default=True,
    help="Free-text labels, comma-separated; 'none' is added when missing.",
)
@click.option(
    "--model",
    "model",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="Checkpoint [the shipped default].",
)
@click.option("--device", default="cpu", show_default=True)
@click.option(
    "--clip-checkpoint",
    type=click.Path(dir_okay=False, path_type=str),
    default=None,
    help="CLIP checkpoint, for clip models queried with uncached labels.",
)
@click.option("--force", is_flag=True, help="Overwrite OUT if it exists.")
@handle_errors
def predict(
    cloud: str,
    out: str,
    labels: str,
    model: str | None,
    device: str,
    clip_checkpoint: str | None,
    force: bool,
) -> None:
    """Label every point of CLOUD (.ply, .pcd or .npy (N, 3); any size, any scale).

    The cloud is sampled to 2048 points, normalised as in training, scored, and each input
    point takes the answer of its nearest sampled point. Prints the share of points per label.
    """
    from afford_logs.predict import predict_cloud_file

    summary = predict_cloud_file(
        src=cloud,
        out=out,
        labels=labels,
        model=model,
        device=device,
        clip_checkpoint=clip_checkpoint,
        force=force,
    )
    click.echo(f"wrote {summary['out']} ({summary['points']} points)")
    for label, share in summary["shares"].items():
        click.echo(f"  {label:<20} {100 * share:6.2f} %")
