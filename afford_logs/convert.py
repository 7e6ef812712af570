"""``convert``: any RealSense-style recording -> an MCAP that Foxglove and Rerun open directly.

Per depth stream a PointCloud2 per frame (built on a few threads, numpy releases the GIL), a
ROS 2 CameraInfo where the recording's own cannot be carried, ``/tf_static`` with the depth ->
colour extrinsics, and every input message carried over as its ROS 2 type, merged in log-time
order. The topic rules (which CameraInfo to write, where) live in :mod:`afford_logs.io.layouts`.
The MCAP chunks (lz4 by default, zstd or none) are compressed on threads too
(:mod:`afford_logs.io.mcap_chunks`); the file's bytes do not depend on the thread count.
"""

from __future__ import annotations

import heapq
import os
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from afford_logs.errors import ConfigError, OutputError, RecordingError
from afford_logs.geometry.deproject import colorize, deproject, voxel_downsample
from afford_logs.pipeline import ordered_map
from afford_logs.types import DepthFrame, Intrinsics

if TYPE_CHECKING:
    from afford_logs.io.bags import Recording
    from afford_logs.io.layouts import Layout
    from afford_logs.io.mcap_chunks import Compression
    from afford_logs.io.mcap_out import McapRos2Writer
    from afford_logs.io.messages import RosMessage
    from afford_logs.io.ros_msgs import TfEdge


def default_workers() -> int:
    """Threads that build clouds (and as many compress chunks) next to the main thread:
    cores - 1, at most 4 (>= 1)."""
    return max(1, min(4, (os.cpu_count() or 2) - 1))


@dataclass(frozen=True)
class _Out:
    """One message to write, ordered by log time, then carried (0) before written (1, 2)."""

    order: int
    msg: RosMessage

    @property
    def key(self) -> tuple[int, int]:
        return self.msg.log_time_ns, self.order


@dataclass
class _Stats:
    frames: int = 0
    points: int = 0
    z_min: float = np.inf
    z_max: float = -np.inf
    carried: int = 0
    written: int = 0  # every message written, /tf_static and the carried ones included
    cloud_ms: list[float] = field(default_factory=list)  # per frame, building its cloud


@dataclass
class _Plan:
    """What this run writes next to the carried messages, decided once per recording."""

    depth_info: bool  # a ROS 2 CameraInfo per frame on each spec.camera_info_out
    color_info: dict[str, str]  # depth topic -> topic of its colour CameraInfo (written once)
    tf_edges: list[TfEdge]  # (depth frame, colour frame, T_depth_color) per stream
    tf_static: bool  # write /tf_static (the input has none, or it is not carried)
    generated: set[str] = field(default_factory=set)  # input topics these replace


def frame_cloud(
    frame: DepthFrame, *, voxel_m: float | None = None
) -> tuple[bytes | bytearray, int, float, float]:
    """Return (PointCloud2 CDR, point count, min z, max z) of one depth frame.

    Points in the depth optical frame, coloured through the extrinsics when the frame has
    colour, thinned to one point per voxel when ``voxel_m`` is given.
    """
    from afford_logs.io.pointcloud2 import encode_pointcloud2

    if not voxel_m:
        return _frame_cloud_columns(frame)
    points, _ = deproject(frame.depth_m, frame.intrinsics)
    rgb = None
    if frame.color is not None and frame.color_intrinsics is not None:
        rgb = colorize(
            points,
            color=frame.color,
            color_intrinsics=frame.color_intrinsics,
            T_color_depth=frame.T_color_depth,
        )
    if rgb is not None:
        points, rgb = voxel_downsample(points, voxel_m, rgb)
    else:
        (points,) = voxel_downsample(points, voxel_m)
    cdr = encode_pointcloud2(
        points=points, fields=None, frame_id=frame.frame_id, stamp_ns=frame.stamp_ns, rgb=rgb
    )
    if not len(points):
        return cdr, 0, np.inf, -np.inf
    return cdr, len(points), float(points[:, 2].min()), float(points[:, 2].max())


def _frame_cloud_columns(frame: DepthFrame) -> tuple[bytes | bytearray, int, float, float]:
    """:func:`frame_cloud` without thinning, column by column (the same bytes, 3x faster).

    Colour is looked up as one packed uint32 per pixel, so a point's colour is one gather.
    """
    from afford_logs.geometry.deproject import color_pixels, deproject_columns
    from afford_logs.io.pointcloud2 import cloud_array_from_columns, cloud_cdr_buffer, columns_dtype

    x, y, z, _ = deproject_columns(frame.depth_m, frame.intrinsics)
    rgb = None
    if frame.color is not None and frame.color_intrinsics is not None:
        flat, ok = color_pixels(
            x,
            y,
            z,
            color_shape=frame.color.shape[:2],
            color_intrinsics=frame.color_intrinsics,
            T_color_depth=frame.T_color_depth,
        )
        rgb = _packed_image(frame.color)[flat]
        rgb[~ok] = 0  # colorize's fill (0, 0, 0)
    # the points are written into the message itself (encode_cloud_array's bytes, no copy)
    cdr, arr = cloud_cdr_buffer(
        columns_dtype(rgb=rgb is not None), len(z), frame_id=frame.frame_id, stamp_ns=frame.stamp_ns
    )
    cloud_array_from_columns(x, y, z, rgb_packed=rgb, out=arr)
    if not len(z):
        return cdr, 0, np.inf, -np.inf
    return cdr, len(z), float(z.min()), float(z.max())


def _packed_image(color: np.ndarray) -> np.ndarray:
    """(H*W,) uint32 ``0x00RRGGBB`` of an (H, W, 3+) uint8 image, as ``pack_rgb`` packs."""
    c = color.reshape(-1, color.shape[-1])
    packed = c[:, 0].astype(np.uint32) << 16
    packed |= c[:, 1].astype(np.uint32) << 8
    packed |= c[:, 2]
    return packed


def convert_recording(
    *,
    src: str | Path,
    dst: str | Path,
    stride: int = 1,
    start_ns: int | None = None,
    end_ns: int | None = None,
    voxel_m: float | None = None,
    points_only: bool = False,
    force: bool = False,
    layout: Layout | str | None = None,
    depth_topic: str | None = None,
    intrinsics: Sequence[float] | Intrinsics | None = None,
    progress: bool = True,
    workers: int | None = None,
    compression: Compression | str = "lz4",
) -> dict[str, Any]:
    """Convert a recording into an MCAP (ROS 2 profile, CDR, ros2msg schemas).

    Per depth stream: a PointCloud2 (x, y, z float32, packed ``rgb`` when colour is known) on
    ``StreamSpec.points_topic`` and a ROS 2 CameraInfo; ``/tf_static`` with the depth -> colour
    extrinsics; unless ``points_only`` every input message carried over as its ROS 2 type
    (CameraInfo with P filled from K where the SDK left it zero). ``start_ns`` / ``end_ns``:
    offsets from the recording start; ``stride``: every n-th frame. Log times and header
    stamps are preserved. ``workers``: threads building clouds, and as many compressing
    the MCAP chunks (default :func:`default_workers`; 0 does both on the calling thread); the
    output is byte for byte the same for any count. ``compression``: of the MCAP chunks,
    lz4 (default), zstd or none. Returns a summary dict.

    Raises:
        RecordingError / LayoutError: bad input. OutputError: output exists, is the input,
        or is not an .mcap. ConfigError: an unknown compression.
    """
    from afford_logs.atomic import atomic_output
    from afford_logs.heap import keep_freed_memory
    from afford_logs.io.bags import open_recording
    from afford_logs.io.mcap_out import McapRos2Writer, compression_of

    keep_freed_memory()  # a 5 MB cloud and its columns a frame, allocated anew each time
    src, dst = Path(src), Path(dst)
    _check_options(dst=dst, stride=stride, voxel_m=voxel_m)
    chunks = compression_of(compression)
    threads = default_workers() if workers is None else max(0, int(workers))
    started = time.perf_counter()
    stats = _Stats()
    with (
        open_recording(src, layout=layout, depth_topic=depth_topic, intrinsics=intrinsics) as rec,
        open_recording(
            src, layout=rec.layout, depth_topic=depth_topic, intrinsics=intrinsics
        ) as rec_msgs,
        atomic_output(dst, force=force, inputs=[src]) as tmp,
    ):
        plan = _plan(rec, points_only=points_only)
        frames = rec.depth_frames(
            stride=stride, start_ns=start_ns, end_ns=end_ns, topics=rec.depth_topics
        )
        frames = _progress(
            frames, total=_frame_total(rec, stride), enabled=progress, desc=f"converting {src.name}"
        )
        build = partial(_timed_cloud, voxel_m=voxel_m)
        built = ordered_map(build, frames, workers=threads)
        clouds = _cloud_messages(built, rec=rec, plan=plan, stats=stats)
        carried = None if points_only else _carried(rec_msgs, start_ns, end_ns, skip=plan.generated)
        with (
            tmp.open("wb") as stream,
            McapRos2Writer(stream, compression=chunks, workers=threads) as writer,
        ):
            stats.written += _write_statics(writer, rec, plan=plan, points_only=points_only)
            _write_streams(writer, clouds, carried, stats=stats)
        if stats.frames == 0:
            raise RecordingError(
                f"{src} has no depth frames on {', '.join(rec.depth_topics)} in the chosen range"
            )
    wall = time.perf_counter() - started
    return {
        "src": str(src),
        "dst": str(dst),
        "layout": rec.layout,
        "depth_topics": rec.depth_topics,
        "points_topics": [s.points_topic for s in rec.specs],
        "frames": stats.frames,
        "points_per_frame": stats.points / max(stats.frames, 1),
        "z_range_m": [stats.z_min, stats.z_max] if stats.points else None,
        "messages_carried": stats.carried,
        "messages_out": stats.written,
        "median_ms": {"cloud": float(np.median(stats.cloud_ms))},
        "compression": chunks.value,
        "wall_s": wall,
        "fps": stats.frames / wall if wall > 0 else None,
    }


def _check_options(*, dst: Path, stride: int, voxel_m: float | None) -> None:
    if dst.suffix.lower() != ".mcap":
        raise OutputError(f"output {dst} must end in .mcap")
    if stride < 1:
        raise RecordingError(f"--stride must be >= 1, got {stride}")
    if voxel_m is not None and not 0 < voxel_m < np.inf:  # nan fails both
        raise ConfigError(f"--voxel must be a finite number > 0 metres, got {voxel_m}")


def _plan(rec: Recording, *, points_only: bool) -> _Plan:
    """Decide the written topics; fail early (no camera_info) before anything is written."""
    from afford_logs.io.layouts import color_info_out, writes_depth_info

    if not rec.specs:
        raise RecordingError(f"{rec.path} carries no depth images to convert")
    for spec in rec.specs:
        rec.intrinsics(spec.depth_topic)
    source = rec.source_layout
    color_info = {}
    for spec in rec.specs:
        topic = color_info_out(spec, source=source)
        if topic is not None:
            color_info[spec.depth_topic] = topic
    edges = [e for e in (rec.color_edge(s.depth_topic) for s in rec.specs) if e is not None]
    has_tf = any(t.topic == "/tf_static" for t in rec.topics)
    plan = _Plan(
        depth_info=points_only or any(writes_depth_info(s, source=source) for s in rec.specs),
        color_info=color_info,
        tf_edges=edges,
        tf_static=bool(edges) and (points_only or not has_tf),
    )
    # topics this run writes replace the input's (e.g. converting a convert output)
    plan.generated = {s.points_topic for s in rec.specs} | set(color_info.values())
    if plan.depth_info:
        plan.generated |= {s.camera_info_out for s in rec.specs}
    if plan.tf_static:
        plan.generated.add("/tf_static")
    return plan


def _write_statics(
    writer: McapRos2Writer, rec: Recording, *, plan: _Plan, points_only: bool
) -> int:
    """The afford-logs metadata record (so the output reads as afford-mcap) and /tf_static;
    return the number of messages written."""
    from afford_logs.io.mcap_out import METADATA_NAME, TF_MESSAGE_MSGDEF
    from afford_logs.io.ros_msgs import TF_MESSAGE, encode_tf_message

    meta = rec.afford_metadata(camera_info_written=True)
    if points_only:
        meta = {**meta, "streams": "[]", "points_only": "true"}
    writer.write_metadata(METADATA_NAME, meta)
    if plan.tf_static:
        writer.write(
            topic="/tf_static",
            msgtype=TF_MESSAGE,
            cdr=encode_tf_message(plan.tf_edges, stamp_ns=0),
            log_time_ns=rec.start_ns,
            msgdef=TF_MESSAGE_MSGDEF,
        )
        return 1
    return 0


def _write_streams(
    writer: McapRos2Writer,
    clouds: Iterator[_Out],
    carried: Iterator[_Out] | None,
    *,
    stats: _Stats,
) -> None:
    """Write the generated messages, merged by log time with the carried ones when given."""
    streams = clouds if carried is None else heapq.merge(carried, clouds, key=lambda o: o.key)
    for out in streams:
        writer.write_message(out.msg)
        stats.carried += out.order == 0
        stats.written += 1


def _timed_cloud(
    frame: DepthFrame, *, voxel_m: float | None
) -> tuple[tuple[bytes | bytearray, int, float, float], float]:
    """:func:`frame_cloud` and the milliseconds it took (the summary's "cloud" stage)."""
    t0 = time.perf_counter()
    out = frame_cloud(frame, voxel_m=voxel_m)
    return out, (time.perf_counter() - t0) * 1e3


def _cloud_messages(
    built: Iterator[tuple[DepthFrame, tuple[tuple[bytes | bytearray, int, float, float], float]]],
    *,
    rec: Recording,
    plan: _Plan,
    stats: _Stats,
) -> Iterator[_Out]:
    """Per frame: the depth CameraInfo (when planned), the colour one once, the cloud."""
    from afford_logs.io.mcap_out import CAMERA_INFO_MSGDEF, POINTCLOUD2_MSGDEF
    from afford_logs.io.messages import RosMessage
    from afford_logs.io.pointcloud2 import POINTCLOUD2
    from afford_logs.io.ros_msgs import CAMERA_INFO, encode_camera_info

    def out(order: int, topic: str, msgtype: str, cdr: bytes, msgdef: str, t: int) -> _Out:
        return _Out(order, RosMessage(topic, msgtype, msgdef, t, t, cdr))

    color_pending = set(plan.color_info.values())  # static: once, with a coloured frame
    for frame, ((cdr, n, z_min, z_max), ms) in built:
        spec, t = rec.spec(frame.topic), frame.log_time_ns
        stats.cloud_ms.append(ms)
        stats.frames += 1
        stats.points += n
        stats.z_min, stats.z_max = min(stats.z_min, z_min), max(stats.z_max, z_max)
        if plan.depth_info:
            info = encode_camera_info(
                frame.intrinsics, frame_id=frame.frame_id, stamp_ns=frame.stamp_ns
            )
            yield out(1, spec.camera_info_out, CAMERA_INFO, info, CAMERA_INFO_MSGDEF, t)
        color_topic = plan.color_info.get(frame.topic)
        if (
            color_topic is not None
            and color_topic in color_pending
            and frame.color_intrinsics is not None
            and frame.color_frame_id
        ):
            color_pending.discard(color_topic)
            info = encode_camera_info(
                frame.color_intrinsics, frame_id=frame.color_frame_id, stamp_ns=frame.stamp_ns
            )
            yield out(1, color_topic, CAMERA_INFO, info, CAMERA_INFO_MSGDEF, t)
        yield out(2, spec.points_topic, POINTCLOUD2, cdr, POINTCLOUD2_MSGDEF, t)


def _carried(
    rec: Recording, start_ns: int | None, end_ns: int | None, *, skip: set[str]
) -> Iterator[_Out]:
    """The input's messages in the chosen range (one-message topics always), CameraInfo fixed."""
    from afford_logs.io.ros_msgs import CAMERA_INFO, fill_camera_info_projection

    origin = rec.start_ns
    lo = origin + start_ns if start_ns is not None else None
    hi = origin + end_ns if end_ns is not None else None
    single = {t.topic for t in rec.topics if t.count <= 1}
    for msg in rec.messages():
        outside = (lo is not None and msg.log_time_ns < lo) or (
            hi is not None and msg.log_time_ns > hi
        )
        # one-message topics (device info, options, extrinsics) describe the whole recording
        if (outside and msg.topic not in single) or msg.topic in skip:
            continue
        if msg.msgtype == CAMERA_INFO:
            try:
                msg = replace(msg, cdr=fill_camera_info_projection(msg.cdr))
            except RecordingError as err:
                raise RecordingError(  # recover keeps whole messages: it cannot mend this one
                    f"{rec.path}: {msg.topic} at log time {msg.log_time_ns} ns: {err}; "
                    "the recording is damaged there"
                ) from err
        yield _Out(0, msg)


def _frame_total(rec: Recording, stride: int) -> int | None:
    counts = {t.topic: t.count for t in rec.topics}
    total = sum((counts.get(t, 0) + stride - 1) // stride for t in rec.depth_topics)
    return total or None


def _progress(
    frames: Iterator[DepthFrame], *, total: int | None, enabled: bool, desc: str
) -> Iterator[DepthFrame]:
    if not enabled:
        return frames
    from tqdm import tqdm

    return iter(tqdm(frames, total=total, desc=desc, unit="frame", file=sys.stderr, leave=False))
