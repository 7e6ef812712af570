"""``afford-logs view``: an infer or convert output MCAP in Rerun."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from afford_logs.cli.common import (
    PORT,
    connect_option,
    force_option,
    handle_errors,
    max_frames_option,
)


@click.command("view")
@click.argument("mcap", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "--save",
    "save",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Write a Rerun recording (.rrd) without opening a viewer (works headless).",
)
@click.option("--spawn", is_flag=True, help="Stream into a native Rerun viewer (needs a display).")
@click.option(
    "--serve",
    is_flag=True,
    help="Host the Rerun web viewer on 127.0.0.1 and print its address; Ctrl-C stops it.",
)
@connect_option
@max_frames_option("Show only the first N frames.")
@force_option("Overwrite an existing --save file.")
@click.option(
    "--web-port", type=PORT, default=9090, show_default=True, help="HTTP port for --serve."
)
@click.option(
    "--grpc-port", type=PORT, default=9876, show_default=True, help="Data port for --serve."
)
@handle_errors
def view(mcap: Path, save: Path | None, **options: Any) -> None:
    """Show MCAP (an output of `infer` or `convert`) in Rerun.

    An infer output shows, per frame: the object points coloured by their most likely
    affordance, one box per object labelled "#id label share", one score colouring per query
    label (tabs of the 3D view), the depth and colour images and per-stage timings. A convert
    output shows its point clouds and images. Pick one of --save, --spawn, --serve or
    --connect (default: --save MCAP-stem.rrd next to the input).

    \b
    Examples:
      afford-logs view run-afford.mcap --save run-afford.rrd   # then: rerun run-afford.rrd
      afford-logs view run-afford.mcap --spawn
      afford-logs view run-afford.mcap --serve
      afford-logs view run-afford.mcap --connect        # a viewer started with `rerun`
    """
    from afford_logs.viz import view_recording

    if not (save or options["spawn"] or options["serve"] or options["connect"] is not None):
        save = mcap.with_suffix(".rrd")
    summary = view_recording(
        src=mcap,
        save=save,
        on_serve=lambda url: click.echo(f"Rerun web viewer: {url}  (Ctrl-C to stop)"),
        **options,  # spawn, serve, connect, max_frames, force, web_port, grpc_port
    )
    if save is not None:
        click.echo(
            f"wrote {save}: {summary['frames']} frames of {summary['primary']} "
            f"in {summary['seconds']:.1f} s; open it with: rerun {save}"
        )
    elif summary["viewer"]:
        click.echo(f"sent {summary['frames']} frames to the Rerun viewer at {summary['viewer']}")
