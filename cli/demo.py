"""``make demo``: the main job end to end on an embedded default, printing each command it runs.

1. render a small synthetic RealSense recording with ground truth (3 objects on a table),
2. ``infer`` on it with the shipped model and its default labels, the 18 OpenAD affordances
   (and a Rerun recording beside the MCAP),
3. ``eval-recording``: object precision / recall and point metrics over the 19 classes against
   the ground truth,
4. when the real RealSense recording of the project's shared data is present, ``infer`` on it
   too,
then say where the outputs are and how to open them.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import click

from afford_logs.cli.main import main as cli_main

OUT = Path("demo-out")
REAL_BAG = Path("..") / "shared" / "data" / "realsense" / "sdk_v3_d435_depth_color_640x480.bag"


def run(args: list[str]) -> None:
    """Run one afford-logs command in this process, echoing it the way a user types it."""
    click.secho("\n$ afford-logs " + shlex.join(args), fg="cyan", err=True)
    try:
        cli_main.main(args=args, prog_name="afford-logs", standalone_mode=False)
    except SystemExit as stop:  # handle_errors exits with 1 after its one-line message
        if stop.code not in (0, None):
            click.secho("demo stopped: the command above failed", fg="red", err=True)
            sys.exit(stop.code)


def main() -> None:
    OUT.mkdir(exist_ok=True)
    rec = OUT / "synthetic.bag"
    out = OUT / "synthetic-afford.mcap"
    run(
        ["synth", "recording", str(rec), "--layout", "realsense-ros1", "--frames", "12",
         "--objects", "3", "--seed", "1", "--force"]
    )  # fmt: skip
    run(["info", str(rec)])
    run(["infer", str(rec), "-o", str(out), "--rrd", str(OUT / "synthetic-afford.rrd"), "--force"])
    run(["eval-recording", str(out)])
    outputs = [out, OUT / "synthetic-afford.rrd"]
    if REAL_BAG.is_file():
        real_out = OUT / "real-afford.mcap"
        run(
            ["infer", str(REAL_BAG), "-o", str(real_out), "--rrd", str(OUT / "real-afford.rrd"),
             "--force"]
        )  # fmt: skip
        outputs += [real_out, OUT / "real-afford.rrd"]
    else:
        click.echo(f"\n(real recording not found at {REAL_BAG}: skipped)", err=True)
    click.secho("\nDemo outputs:", bold=True)
    for path in outputs:
        click.echo(f"  {path}")
    click.echo(
        "\nOpen them:\n"
        f"  .venv/bin/rerun {OUT / 'synthetic-afford.rrd'}          # Rerun viewer\n"
        f"  .venv/bin/afford-logs view {out} --spawn   # or --serve for the web viewer\n"
        f"  Foxglove: open {out} (topics /afford/points, /afford/frame)"
    )


if __name__ == "__main__":
    main()
