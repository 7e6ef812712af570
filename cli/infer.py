"""``afford-logs infer REC -o OUT.mcap [--labels "grasp, pour"]``: affordances per object per frame."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import click

from afford_logs.cli.common import (
    RUN_JSON_HELP,
    compression_option,
    connect_option,
    device_option,
    echo_summary,
    file_option,
    force_option,
    handle_errors,
    json_option,
    labels_option,
    localizer_option,
    max_frames_option,
    model_option,
    output_option,
    quiet_option,
    runtime_option,
    stride_option,
)
from afford_logs.labels import describe_labels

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
        f"labels            {describe_labels(s.labels)}",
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
@output_option("Output .mcap: every input message plus /afford/points and /afford/frame.")
@labels_option(
    'Free-text affordance labels, comma separated, e.g. "grasp, pour, cut"; none is added.',
    openad_default=True,
)
@model_option("Checkpoint from `afford-logs train` (default: the shipped model).")
@device_option("Where the model runs.", choices=("cpu", "cuda"))
@runtime_option()
@stride_option("Run on every N-th depth frame (all messages are still carried over).")
@max_frames_option("Stop after this many processed frames.")
@localizer_option
@file_option("--rrd", help="Also write a Rerun recording (.rrd) of the run.")
@connect_option
@click.option(
    "--spawn",
    is_flag=True,
    help="Open a native Rerun viewer and stream into it as it goes (needs a display).",
)
@click.option(
    "--geometry-workers",
    "geometry_processes",
    type=click.IntRange(min=0),
    default=None,
    metavar="N",
    help="Worker processes that cut the frames (deproject, localize, sample) beside the "
    "model: default 2 where there is a second core, else 0 (threads of this process). The "
    "output is the same for any N; more may help on a machine with many cores.",
)
@compression_option
@force_option("Overwrite OUTPUT (and --rrd) if they exist.")
@quiet_option
@json_option(RUN_JSON_HELP)
@handle_errors
def infer(recording: str, output: str, quiet: bool, as_json: bool, **options: Any) -> None:
    """Find the objects in each depth frame of RECORDING and predict, for every point, which
    of the LABELS it affords (by default the 18 OpenAD affordances); write the predictions
    into an MCAP next to every input message.

    RECORDING is any recording `convert` reads (RealSense SDK bag, realsense-ros ROS 1 bag or
    rosbag2) or an MCAP written by `convert`. Per frame: support plane removal, clustering,
    2048-point sampling per object, each object turned into its gravity-aligned object frame,
    one batched model pass, predictions mapped back to every object point. See
    schemas/README.md for the channels.

    \b
    Example:
      afford-logs infer run.bag -o run-afford.mcap --rrd run.rrd  # all 18 OpenAD affordances
      afford-logs infer run.bag -o run-afford.mcap --labels "grasp, contain" --rrd run.rrd
      afford-logs infer run.bag -o run-afford.mcap --labels "grasp" --connect  # watch it live
    """
    from afford_logs.infer import infer_recording
    from afford_logs.run_summary import infer_run

    # the other options are infer_recording's keyword arguments, by name
    summary = infer_recording(src=recording, dst=output, progress=not quiet, **options)
    echo_summary(format_summary(summary), infer_run(summary), as_json=as_json)
