"""``afford-logs infer REC -o OUT.mcap --labels "grasp, pour"``: affordances per object per frame."""

from __future__ import annotations

from typing import TYPE_CHECKING

import click

from afford_logs.cli.common import connect_option, handle_errors

if TYPE_CHECKING:
    from afford_logs.infer import InferSummary


def format_summary(s: InferSummary) -> str:
    """Return the end-of-run table: frames, objects per frame, median ms per stage, labels."""
    counts = s.objects_per_frame
    lines = [
        f"wrote {s.dst}"
        + (f" and {s.rrd}" if s.rrd else "")
        + (f"; streamed to the Rerun viewer at {s.viewer}" if s.viewer else ""),
        f"frames            {s.frames}   ({s.fps:.2f} frames/s end to end, {s.wall_s:.1f} s)",
        f"objects per frame min {min(counts)}  median {sorted(counts)[len(counts) // 2]}  "
        f"max {max(counts)}",
        f"labels            {', '.join(s.labels)}",
        "",
        f"{'stage':<12}{'median ms':>10}",
    ]
    for stage, ms in s.median_ms.items():
        lines.append(f"{stage:<12}{ms:>10.1f}")
    lines += ["", f"{'object':<8}{'frames':>7}  {'dominant label':<20}{'share':>6}"]
    for oid, (label, share, seen) in sorted(s.dominant.items()):
        lines.append(f"{oid:<8}{seen:>7}  {label:<20}{share:>6.2f}")
    return "\n".join(lines)


@click.command("infer")
@click.argument("recording", type=click.Path(path_type=str))
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(path_type=str),
    help="Output .mcap: every input message plus /afford/points and /afford/frame.",
)
@click.option(
    "--labels",
    required=True,
    help='Free-text affordance labels, comma separated, e.g. "grasp, pour, cut"; none is added.',
)
@click.option(
    "--model",
    default=None,
    type=click.Path(path_type=str),
    help="Checkpoint from `afford-logs train` (default: the shipped model).",
)
@click.option(
    "--device",
    default="cpu",
    show_default=True,
    type=click.Choice(["cpu", "cuda"]),
    help="Where the model runs.",
)
@click.option(
    "--stride",
    default=1,
    show_default=True,
    type=click.IntRange(min=1),
    help="Run on every N-th depth frame (all messages are still carried over).",
)
@click.option(
    "--max-frames",
    default=None,
    type=click.IntRange(min=1),
    help="Stop after this many processed frames.",
)
@click.option(
    "--rrd",
    default=None,
    type=click.Path(path_type=str),
    help="Also write a Rerun recording (.rrd) of the run.",
)
@connect_option
@click.option(
    "--spawn",
    is_flag=True,
    help="Open a native Rerun viewer and stream into it as it goes (needs a display).",
)
@click.option("--force", is_flag=True, help="Overwrite OUTPUT (and --rrd) if they exist.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@handle_errors
def infer(
    recording: str,
    output: str,
    labels: str,
    model: str | None,
    device: str,
    stride: int,
    max_frames: int | None,
    rrd: str | None,
    connect: str | None,
    spawn: bool,
    force: bool,
    quiet: bool,
) -> None:
    """Find the objects in each depth frame of RECORDING and predict, for every point, which
    of the LABELS it affords; write the predictions into an MCAP next to every input message.

    RECORDING is any recording `convert` reads (RealSense SDK bag, realsense-ros ROS 1 bag or
    rosbag2) or an MCAP written by `convert`. Per frame: support plane removal, clustering,
    2048-point sampling per object, one batched model pass, predictions mapped back to every
    object point. See schemas/README.md for the channels.

    \b
    Example:
      afford-logs infer run.bag -o run-afford.mcap --labels "grasp, contain" --rrd run.rrd
      afford-logs infer run.bag -o run-afford.mcap --labels "grasp" --connect  # watch it live
    """
    from afford_logs.infer import infer_recording

    summary = infer_recording(
        src=recording,
        dst=output,
        labels=labels,
        model=model,
        device=device,
        stride=stride,
        max_frames=max_frames,
        rrd=rrd,
        connect=connect,
        spawn=spawn,
        force=force,
        progress=not quiet,
    )
    click.echo(format_summary(summary))
