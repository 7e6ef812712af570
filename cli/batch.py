"""``afford-logs batch SRC... -o OUT_DIR``: infer over many recordings on a Ray cluster."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

import click

from afford_logs.cli.common import (
    count_option,
    force_option,
    handle_errors,
    labels_option,
    max_frames_option,
    model_option,
    quiet_option,
    runtime_option,
    stride_option,
)

if TYPE_CHECKING:
    from afford_logs.batch import BatchSummary

FAILED_SHOWN = 10  # failures listed on the terminal; the manifest has all of them


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")


def format_summary(s: BatchSummary) -> str:
    """Return the end-of-run lines: counts per status, frames, wall time, the failures."""
    from afford_logs.batch import Status

    lines = [
        f"{_count(len(s.rows), 'recording')} on {_count(s.workers, 'worker')} ({s.cluster}) in "
        f"{s.wall_s:.1f} s: "
        f"{s.count(Status.OK)} ok, {s.count(Status.SKIPPED)} skipped, "
        f"{s.count(Status.FAILED)} failed; {s.frames} frames",
        f"manifest {s.manifest}",
    ]
    for row in s.failed[:FAILED_SHOWN]:
        lines.append(f"failed   {row.source}: {row.error}")
    if len(s.failed) > FAILED_SHOWN:
        lines.append(f"... and {len(s.failed) - FAILED_SHOWN} more failures in the manifest")
    return "\n".join(lines)


@click.command("batch")
@click.argument("sources", nargs=-1, required=True, type=click.Path(path_type=str))
@click.option(
    "-o",
    "--output",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False, path_type=str),
    help="Output folder (created): <name>-afford.mcap per recording and manifest.jsonl.",
)
@labels_option(
    'Free-text affordance labels, comma separated, e.g. "grasp, pour, cut"; none is added.'
)
@model_option("Checkpoint from `afford-logs train` (default: the shipped model).")
@count_option(
    "--workers",
    default=None,
    help="Ray workers, each loads the model once (default: one per CPU of the machine or "
    "cluster, and no more than can work); beyond one per recording, workers of one CPU help "
    "the running recordings with their frames, up to 3 each.",
)
@count_option("--cpus-per-worker", default=1, help="CPUs (and model threads) each worker holds.")
@runtime_option()
@click.option(
    "--address",
    default=None,
    help="Join a running Ray cluster: auto, HOST:6379 or ray://HOST:10001 (default: start a "
    "local one and stop it at the end).",
)
@click.option("--resume", is_flag=True, help="Skip recordings whose output exists and is complete.")
@force_option("Overwrite outputs (and .rrd) that exist.")
@click.option("--rrd", is_flag=True, help="Also write <name>-afford.rrd (Rerun) per recording.")
@stride_option("Run on every N-th depth frame (all messages are still carried over).")
@max_frames_option("Stop each recording after this many processed frames.")
@quiet_option
@handle_errors
def batch(
    sources: tuple[str, ...],
    out_dir: str,
    labels: str,
    model: str | None,
    workers: int | None,
    cpus_per_worker: int,
    runtime: str,
    address: str | None,
    resume: bool,
    force: bool,
    rrd: bool,
    stride: int,
    max_frames: int | None,
    quiet: bool,
) -> None:
    """Run `infer` on every recording in SOURCES on a Ray cluster: each worker loads the model
    once and takes the next recording when it is free, the largest first; with none left to
    start, a free worker helps a running one with its frames. A recording that fails
    is recorded in OUT_DIR/manifest.jsonl and the others go on; the exit status is 1 when any
    failed.

    SOURCES are recordings or folders, searched recursively for .bag, .db3 and .mcap files; a
    rosbag2 folder (with metadata.yaml) is one recording. Each becomes
    OUT_DIR/<name>-afford.mcap. On a cluster, SOURCES and OUT_DIR must be on a filesystem that
    every node mounts at the same path (see the README).

    \b
    Examples:
      afford-logs batch runs/ -o out/ --labels "grasp, contain"
      afford-logs batch runs/ -o out/ --labels "grasp, contain" --resume
      afford-logs batch /mnt/fleet/2026-12-14 -o /mnt/fleet/afford --labels grasp --address auto
    """
    from afford_logs.batch import run_batch

    summary = run_batch(
        sources=sources,
        out_dir=out_dir,
        labels=labels,
        model=model,
        workers=workers,
        cpus_per_worker=cpus_per_worker,
        runtime=runtime,
        address=address,
        resume=resume,
        force=force,
        rrd=rrd,
        stride=stride,
        max_frames=max_frames,
        progress=not quiet,
    )
    click.echo(format_summary(summary))
    if summary.failed:
        click.echo(
            f"error: {len(summary.failed)} of {len(summary.rows)} recordings failed; "
            f"see {summary.manifest}",
            err=True,
        )
        sys.exit(1)
