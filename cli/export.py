"""``afford-logs export REC OUT_DIR``: object crops of a recording as OpenAD dataset records."""

from __future__ import annotations

import click

from afford_logs.cli.common import handle_errors


@click.command("export")
@click.argument("recording", type=click.Path(path_type=str))
@click.argument("out_dir", type=click.Path(path_type=str))
@click.option(
    "--split",
    default="train",
    show_default=True,
    type=click.Choice(["train", "val", "test"]),
    help="Split name in the file name (partial_view_<split>_data.pkl).",
)
@click.option(
    "--stride",
    default=1,
    show_default=True,
    type=click.IntRange(min=1),
    help="Use every N-th depth frame.",
)
@click.option("--max-frames", default=None, type=click.IntRange(min=1), help="Stop after N frames.")
@click.option("--force", is_flag=True, help="Overwrite existing files in OUT_DIR.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@handle_errors
def export(
    recording: str,
    out_dir: str,
    split: str,
    stride: int,
    max_frames: int | None,
    force: bool,
    quiet: bool,
) -> None:
    """Localize the objects of RECORDING (any recording `infer` reads, or an MCAP of
    `convert` / `infer`), sample 2048 points per object as for the model, and write them to
    OUT_DIR as OpenAD partial-view records: one record per tracked object, one view per
    frame, labels `none` until annotated. export_index.json maps each view back to its frame,
    object id and pixels.
    """
    from afford_logs.export import export_recording

    res = export_recording(
        src=recording,
        out_dir=out_dir,
        split=split,
        stride=stride,
        max_frames=max_frames,
        force=force,
        progress=not quiet,
    )
    click.echo(
        f"wrote {res['objects']} objects, {res['views']} views from {res['frames']} frames: "
        f"{res['pkl']} (+ {res['index']})"
    )
