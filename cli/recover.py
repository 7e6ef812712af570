"""``afford-logs recover BROKEN -o FIXED``: every complete message of a damaged recording."""

from __future__ import annotations

import json

import click

from afford_logs.cli.common import force_option, handle_errors, json_option


@click.command("recover")
@click.argument("recording", type=click.Path(path_type=str))
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(path_type=str),
    help="The recovered recording: same kind as the input (.bag, .mcap, .db3, or a folder).",
)
@force_option("Overwrite OUTPUT if it is an existing file.")
@json_option("Print the summary as JSON (kept and lost per topic, damage found).")
@handle_errors
def recover(recording: str, output: str, force: bool, as_json: bool) -> None:
    """Rescue every complete message of RECORDING into a new, readable OUTPUT.

    \b
    - a ROS 1 .bag without its index (the recording was stopped by a crash) or cut short:
      scanned record by record, like `rosbag reindex`;
    - an .mcap without summary or footer, or with damaged chunks: every chunk that
      decompresses and matches its CRC is kept, like `mcap recover`;
    - a rosbag2 folder whose metadata.yaml is missing or stale, or a .db3 SQLite refuses:
      rebuilt from its storage files (page by page when SQLite cannot open them).

    Prints the messages kept and lost per topic. The input is only read; OUTPUT is written
    under a temporary name and renamed when complete.

    \b
    Example:
      afford-logs recover crashed.bag -o crashed-fixed.bag && afford-logs info crashed-fixed.bag
    """
    from afford_logs.io.recover import recover_recording

    summary = recover_recording(src=recording, dst=output, force=force)
    if as_json:
        click.echo(json.dumps(summary.as_dict()))
        return
    total = summary.kept + summary.lost
    more = " or more" if summary.unknown_loss else ""
    click.echo(
        f"wrote {summary.dst} ({summary.container}): kept {summary.kept} messages, lost "
        f"{summary.lost}{more}{f' of {total}' if not summary.unknown_loss else ''}, "
        f"{summary.wall_s:.1f} s"
    )
    width = max((len(t.topic) for t in summary.topics), default=5)
    click.echo(f"{'topic':<{width}}  {'kept':>7} {'lost':>7}")
    for t in summary.topics:
        click.echo(f"{t.topic:<{width}}  {t.kept:>7} {t.lost:>7}")
    if summary.unattributed:
        click.echo(f"{'(topic record lost)':<{width}}  {0:>7} {summary.unattributed:>7}")
    for note in summary.damage[:10]:
        click.echo(f"damage: {note}")
    if len(summary.damage) > 10:
        click.echo(f"damage: ... and {len(summary.damage) - 10} more places")
    if summary.unknown_loss:
        click.echo(
            "the damaged part held an unknown number of further messages (no index survived)"
        )
