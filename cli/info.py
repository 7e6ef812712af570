"""``afford-logs info REC``: what a recording holds."""

from __future__ import annotations

import json

import click

from afford_logs.cli.common import depth_topic_option, handle_errors, json_option


def _format(info: dict) -> str:
    layout = info["layout"]
    if info.get("source_layout") and info["source_layout"] != layout:
        layout += f" (converted from {info['source_layout']})"
    lines = [f"recording   {info['path']}", f"layout      {layout}"]
    res = info.get("resolution")
    if res:
        lines.append(f"resolution  {res[0]}x{res[1]}")
    intr = info.get("intrinsics")
    if intr:
        lines.append(
            f"intrinsics  fx {intr['fx']:.2f}  fy {intr['fy']:.2f}  cx {intr['cx']:.2f}  "
            f"cy {intr['cy']:.2f}  ({intr['model']}, from {info.get('camera_info_topic')})"
        )
    else:
        lines.append("intrinsics  none (no camera_info; convert with --intrinsics fx,fy,cx,cy)")
    if "depth_scale" in info:
        lines.append(f"depth scale {info['depth_scale']:g} m per unit")
    lines.append(f"duration    {info['duration_s']:.3f} s")
    if info.get("first_stamp_ns") is not None:
        lines.append(
            f"stamps      {info['first_stamp_ns']} .. {info['last_stamp_ns']} ns (header, "
            f"{info['depth_frames']} depth frames)"
        )
    lines.append(f"log time    {info['first_log_time_ns']} .. {info['last_log_time_ns']} ns")
    lines.append(f"depth       {', '.join(info['depth_topics']) or 'none'}")
    if info.get("ground_truth"):
        lines.append("ground truth  yes (afford_gt topics)")
    width = max((len(s["topic"]) for s in info["streams"]), default=10)
    lines.append("")
    lines.append(f"{'topic':<{width}}  {'type':<36} {'count':>6} {'rate_hz':>8}")
    for s in info["streams"]:
        rate = f"{s['rate_hz']:.2f}" if s["rate_hz"] else "-"
        lines.append(f"{s['topic']:<{width}}  {s['type']:<36} {s['count']:>6} {rate:>8}")
    return "\n".join(lines)


@click.command("info")
@click.argument("recording", type=click.Path(exists=False, dir_okay=True, path_type=str))
@json_option("Print the summary as JSON.")
@click.option("--layout", default=None, help="Layout to assume instead of detecting it.")
@depth_topic_option("Depth topic to describe (default: the first).")
@handle_errors
def info(recording: str, as_json: bool, layout: str | None, depth_topic: str | None) -> None:
    """Show what RECORDING holds: layout, every stream (topic, type, count, rate), depth
    resolution, intrinsics, depth scale, duration and first/last stamps.

    RECORDING is a .bag (realsense-ros ROS 1 or RealSense SDK), a rosbag2 folder, .db3 or .mcap.
    """
    from afford_logs.io.bags import open_recording

    with open_recording(recording, layout=layout, depth_topic=depth_topic) as rec:
        summary = rec.info()
    click.echo(json.dumps(summary, indent=2) if as_json else _format(summary))
