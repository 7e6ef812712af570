"""``afford-logs convert REC -o OUT.mcap``: point clouds for Foxglove and Rerun."""

from __future__ import annotations

import click

from afford_logs.cli.common import handle_errors
from afford_logs.io.layouts import Layout


def _intrinsics(
    ctx: click.Context, param: click.Parameter, value: str | None
) -> tuple[float, ...] | None:
    if value is None:
        return None
    try:
        vals = tuple(float(v) for v in value.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 4 or vals[0] <= 0 or vals[1] <= 0:
        raise click.BadParameter(
            "expected four numbers fx,fy,cx,cy (pixels), e.g. 390.4,390.4,331.4,242.2"
        )
    return vals


@click.command("convert")
@click.argument("recording", type=click.Path(path_type=str))
@click.option(
    "-o", "--output", required=True, type=click.Path(path_type=str), help="Output .mcap file."
)
@click.option(
    "--stride",
    default=1,
    show_default=True,
    type=click.IntRange(min=1),
    help="Keep every N-th depth frame.",
)
@click.option(
    "--start",
    default=None,
    type=click.FloatRange(min=0),
    help="Start, seconds from the recording start.",
)
@click.option(
    "--end",
    default=None,
    type=click.FloatRange(min=0),
    help="End, seconds from the recording start.",
)
@click.option(
    "--voxel",
    default=None,
    type=click.FloatRange(min=0, min_open=True),
    help="Voxel size (m) to thin the clouds.",
)
@click.option(
    "--points-only",
    is_flag=True,
    help="Write only clouds, camera_info and tf, not the input messages.",
)
@click.option("--force", is_flag=True, help="Overwrite OUTPUT if it exists.")
@click.option(
    "--layout",
    default=None,
    type=click.Choice([layout.value for layout in Layout]),
    help="Layout to assume instead of detecting it.",
)
@click.option("--depth-topic", default=None, help="Convert only this depth topic.")
@click.option(
    "--intrinsics",
    default=None,
    callback=_intrinsics,
    help="fx,fy,cx,cy for recordings without camera_info.",
)
@click.option("--quiet", is_flag=True, help="No progress bar.")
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
    quiet: bool,
) -> None:
    """Convert RECORDING into an MCAP that Foxglove and Rerun open directly.

    Writes per depth stream a sensor_msgs/msg/PointCloud2 (x, y, z float32 in the camera
    optical frame, plus packed rgb when colour is known), a ROS 2 CameraInfo, /tf_static with
    the depth-to-colour extrinsics, and, unless --points-only, every input message as its
    ROS 2 type. Log times and header stamps are kept. The output is written under a temporary
    name and renamed when complete; the input is never overwritten.
    """
    from afford_logs.convert import convert_recording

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
    )
    click.echo(
        f"wrote {summary['dst']}: {summary['frames']} clouds on {', '.join(summary['points_topics'])} "
        f"({summary['points_per_frame']:.0f} points per frame), {summary['messages_carried']} "
        f"messages carried, {summary['wall_s']:.2f} s ({summary['fps']:.1f} frames/s)"
    )
