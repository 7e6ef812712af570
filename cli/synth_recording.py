"""``afford-logs synth recording``: a synthetic RealSense recording with ground truth."""

from __future__ import annotations

import re
from typing import Any

import click

from afford_logs.cli.common import (
    count_option,
    force_option,
    handle_errors,
    layout_option,
    quiet_option,
    seed_option,
    switch_option,
)
from afford_logs.data.scenes import synth_recording
from afford_logs.io.layouts import WRITABLE_LAYOUTS


def _parse_size(ctx: click.Context, param: click.Parameter, value: str) -> tuple[int, int]:
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", value)
    if not match:
        raise click.BadParameter(f"{value!r} is not WIDTHxHEIGHT, for example 640x480")
    return int(match.group(1)), int(match.group(2))


@click.command("recording")
@click.argument("out", type=click.Path(dir_okay=True, writable=True))
@layout_option(
    "Topic layout to write, as the real tool would (realsense-ros ROS 1 / ROS 2, "
    "SDK v3 bag before / since 2.49, SDK 2.58 .db3).",
    choices=[layout.value for layout in WRITABLE_LAYOUTS],
    default="realsense-ros1",
)
@count_option("--frames", default=90, help="Frames at 30 fps.")
@click.option(
    "--objects",
    type=click.IntRange(1, 12),
    default=3,
    show_default=True,
    help="Shapes on the table.",
)
@seed_option("Scene, camera path and noise.")
@switch_option("--noise", help="D435-like depth noise and holes.")
@switch_option(
    "--accel",
    help="A D435i's accelerometer stream (realsense-ros <ns>/accel/sample, SDK "
    "Accel_0/imu/data; sdk-db3 has none).",
)
@click.option(
    "--size",
    default="640x480",
    show_default=True,
    callback=_parse_size,
    help="Depth and colour resolution WIDTHxHEIGHT (intrinsics scale with it).",
)
@force_option("Overwrite OUT if it exists.")
@quiet_option
@handle_errors
def recording(out: str, size: tuple[int, int], accel: bool, quiet: bool, **scene: Any) -> None:
    """Render a tabletop scene into a RealSense-style recording OUT with ground truth.

    A table with OBJECTS procedural shapes on it, seen by a D435-like camera moving on a
    smooth arc 0.6-1.4 m away: ray-cast depth (16-bit mm, noise growing with depth squared,
    holes at edges), shaded colour through realistic depth-to-colour extrinsics, and per-pixel
    object ids and affordance ids on extra topics (<ns>/afford_gt/object_ids and
    <ns>/afford_gt/affordance_ids), so `afford-logs eval-recording` needs nothing else. A
    D435i's accelerometer (gravity, with bias and noise) is recorded too unless --no-accel.

    OUT's extension picks the container: .bag for realsense-ros1 and the sdk-bag layouts;
    .db3, .mcap or none (a rosbag2 folder) for realsense-ros2; .db3 for sdk-db3.

    \b
    Example:
      afford-logs synth recording table.bag --layout sdk-bag --frames 100 --objects 3
    """
    width, height = size
    # the other options (layout, frames, objects, seed, noise, force) are synth_recording's
    # keyword arguments, by name
    summary = synth_recording(
        out, width=width, height=height, accelerometer=accel, progress=not quiet, **scene
    )
    names = ", ".join(o["category"] for o in summary["objects"])
    click.echo(
        f"wrote {summary['path']}: {scene['layout']}, {summary['frames']} frames {width}x{height}, "
        f"{len(summary['objects'])} objects ({names}), {summary['seconds']:.1f} s "
        f"({summary['render_ms_per_frame']:.0f} ms/frame rendering)"
    )
