"""The ``afford-logs`` command group; subcommands load lazily so ``--help`` starts fast."""

from __future__ import annotations

import importlib
from typing import Any

import click

from afford_logs.cli.common import DEBUG_KEY, interrupted
from afford_logs.interrupts import signals_as_interrupt

# name -> (module, attribute, one-line help). The help is here so that ``afford-logs --help``
# does not import any subcommand module.
COMMANDS: dict[str, tuple[str, str, str]] = {
    "synth": (
        "afford_logs.cli.synth",
        "synth",
        "Synthetic affordance shapes, datasets and recordings.",
    ),
    "info": (
        "afford_logs.cli.info",
        "info",
        "Show a recording's layout, streams, intrinsics and times.",
    ),
    "convert": (
        "afford_logs.cli.convert",
        "convert",
        "Convert a recording to MCAP point clouds (Foxglove, Rerun).",
    ),
    "view": (
        "afford_logs.cli.view",
        "view",
        "Show an infer or convert output MCAP in Rerun (.rrd, viewer, web).",
    ),
    "train": (
        "afford_logs.cli.train",
        "train",
        "Train the part teacher, the student (KD, TPC) or the OpenAD baseline.",
    ),
    "eval": (
        "afford_logs.cli.eval",
        "eval_cmd",
        "OpenAD metrics (mIoU, Acc, mAcc) of a checkpoint on a split.",
    ),
    "predict": (
        "afford_logs.cli.predict",
        "predict",
        "Label every point of one object cloud (.ply/.pcd/.npy).",
    ),
    "infer": (
        "afford_logs.cli.infer",
        "infer",
        "Find objects per frame, predict affordances, write them into MCAP.",
    ),
    "batch": (
        "afford_logs.cli.batch",
        "batch",
        "Infer over many recordings on a Ray cluster (local by default), with a manifest.",
    ),
    "eval-recording": (
        "afford_logs.cli.eval_recording",
        "eval_recording",
        "Object precision/recall and point mIoU of an infer output.",
    ),
    "recover": (
        "afford_logs.cli.recover",
        "recover",
        "Rescue every complete message of a damaged recording (bag, MCAP, rosbag2).",
    ),
    "export": (
        "afford_logs.cli.export",
        "export",
        "Write a recording's object crops as OpenAD pkl records.",
    ),
}


class LazyGroup(click.Group):
    """A click group that imports a subcommand's module only when that command runs."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in COMMANDS:
            return None
        module_name, attr, _ = COMMANDS[cmd_name]
        return getattr(importlib.import_module(module_name), attr)  # type: ignore[no-any-return]

    def invoke(self, ctx: click.Context) -> Any:
        """Run the command with SIGTERM / SIGHUP unwinding like Ctrl-C (outputs cleaned up)."""
        with signals_as_interrupt():
            try:
                return super().invoke(ctx)
            except KeyboardInterrupt as interrupt:  # outside a command's own handler
                interrupted(interrupt)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, COMMANDS[name][2]) for name in self.list_commands(ctx)]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="afford-logs")
@click.option(
    "--debug",
    is_flag=True,
    help="Show the Python traceback of an unexpected error (also AFFORD_LOGS_DEBUG=1).",
)
@click.pass_context
def main(ctx: click.Context, debug: bool) -> None:
    """afford-logs: offline log replay and dataset tooling over MCAP for open-vocabulary 3D
    affordance detection.

    \b
    Typical run:
      afford-logs info run.bag
      afford-logs convert run.bag -o run.mcap
      afford-logs infer run.bag -o run-afford.mcap --labels "grasp, pour"
      afford-logs view run-afford.mcap --spawn
    """
    ctx.meta[DEBUG_KEY] = debug
    from afford_logs.heap import keep_freed_memory

    keep_freed_memory()  # every command's per-frame arrays: see afford_logs.heap


if __name__ == "__main__":
    main()
