"""``afford-logs convert REC -o OUT.mcap``: point clouds for Foxglove and Rerun."""

from __future__ import annotations

import math

import click

from afford_logs.cli.common import (
    RUN_JSON_HELP,
    Decorator,
    compression_option,
    depth_topic_option,
    echo_summary,
    finite_float,
    force_option,
    handle_errors,
    json_option,
    layout_option,
    output_option,
    quiet_option,
    stride_option,
)
from afford_logs.io.layouts import Layout
from afford_logs.io.mcap_chunks import Compression


def _intrinsics(
    ctx: click.Context, param: click.Parameter, value: str | None
) -> tuple[float, ...] | None:
    if value is None:
        return None
    try:
        vals = tuple(float(v) for v in value.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 4 or not all(math.isfinite(v) for v in vals) or vals[0] <= 0 or vals[1] <= 0:
        raise click.BadParameter(
            "expected four numbers fx,fy,cx,cy (pixels), e.g. 390.4,390.4,331.4,242.2"
        )
    return vals


def _seconds_option(name: str, help: str) -> Decorator:
    return click.option(name, default=None, type=finite_float(0), help=help)


@click.command("convert")
@click.argument("recording", type=click.Path(path_type=str))
@output_option("Output .mcap file.")
@stride_option("Keep every N-th depth frame.")
@_seconds_option("--start", "Start, seconds from the recording start.")
@_seconds_option("--end", "End, seconds from the recording start.")
@click.option(
    "--voxel",
    default=None,
    type=finite_float(0, low_open=True),
    help="Voxel size (m) to thin the clouds.",
)
@click.option(
    "--points-only",
    is_flag=True,
    help="Write only clouds, camera_info and tf, not the input messages.",
)
@force_option("Overwrite OUTPUT if it exists.")
@layout_option(
    "Layout to assume instead of detecting it.", choices=[layout.value for layout in Layout]
)
@depth_topic_option("Convert only this depth topic.")
@click.option(
    "--intrinsics",
    default=None,
    callback=_intrinsics,
    help="fx,fy,cx,cy for recordings without camera_info.",
)
@compression_option
@quiet_option
@json_option(RUN_JSON_HELP)
@handle_errors
def convert(
    recording: str,
    output: str,
    stride: int,
    start: float | None,
    end: float | None,
    voxel: float | None,
    points_only: bool,
    force: bool,
    layout: str | None,
    depth_topic: str | None,
    intrinsics: tuple[float, ...] | None,
    compression: str,
    quiet: bool,
    as_json: bool,
) -> None:
    """Convert RECORDING into an MCAP that Foxglove and Rerun open directly.

    Writes per depth stream a sensor_msgs/msg/PointCloud2 (x, y, z float32 in the camera
    optical frame, plus packed rgb when colour is known), a ROS 2 CameraInfo, /tf_static with
    the depth-to-colour extrinsics, and, unless --points-only, every input message as its
    ROS 2 type. Log times and header stamps are kept. The output is written under a temporary
    name and renamed when complete; the input is never overwritten.
    """
    from afford_logs.convert import convert_recording
    from afford_logs.run_summary import convert_run

    if start is not None and end is not None and end < start:
        raise click.BadParameter(f"--end {end} is before --start {start}", param_hint="--end")
    summary = convert_recording(
        src=recording,
        dst=output,
        stride=stride,
        start_ns=int(start * 1e9) if start is not None else None,
        end_ns=int(end * 1e9) if end is not None else None,
        voxel_m=voxel,
        points_only=points_only,
        force=force,
        layout=layout,
        depth_topic=depth_topic,
        intrinsics=intrinsics,
        progress=not quiet,
        compression=Compression(compression),
    )
    text = (
        f"wrote {summary['dst']}: {summary['frames']} clouds on {', '.join(summary['points_topics'])} "
        f"({summary['points_per_frame']:.0f} points per frame), {summary['messages_carried']} "
        f"messages carried, {summary['wall_s']:.2f} s ({summary['fps']:.1f} frames/s)"
    )
    echo_summary(text, convert_run(summary), as_json=as_json)
