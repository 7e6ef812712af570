"""Recording -> outputs: ``convert`` (point clouds into MCAP) and ``info``.

The infer pipeline lives in :mod:`afford_logs.infer`; this module holds the conversion that
turns any RealSense-style recording into an MCAP that Foxglove and Rerun open directly.
"""

from __future__ import annotations

import heapq
import os
import sys
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from afford_logs.errors import OutputError, RecordingError
from afford_logs.geometry.deproject import colorize, deproject, voxel_downsample
from afford_logs.infer import infer_recording as infer_recording  # re-export (infer pipeline)
from afford_logs.io.layouts import Layout
from afford_logs.types import DepthFrame, Intrinsics

_T = TypeVar("_T")


def default_workers() -> int:
    """Threads that build clouds next to the main thread: cores - 1, at most 4 (>= 1)."""
    return max(1, min(4, (os.cpu_count() or 2) - 1))


@dataclass(frozen=True)
class _Out:
    """One message to write, ordered by log time (then by source order)."""

    log_time_ns: int
    order: int
    topic: str
    msgtype: str
    cdr: bytes
    msgdef: str | None = None


def recording_info(
    *,
    src: str | Path,
    layout: str | None = None,
    depth_topic: str | None = None,
) -> dict[str, Any]:
    """Return :meth:`Recording.info` of a recording (layout, streams, intrinsics, times)."""
    from afford_logs.io.bags import open_recording

    with open_recording(src, layout=layout, depth_topic=depth_topic) as rec:
        return rec.info()


def _fix_camera_info(cdr: bytes) -> bytes:
    """Fill P from K (and R with identity) when a CameraInfo left them zero, as the SDK does."""
    from afford_logs.io.mcap_out import deserialize_ros2, serialize_ros2

    msg = deserialize_ros2(cdr, "sensor_msgs/msg/CameraInfo")
    k = np.asarray(msg.k, dtype=np.float64)
    if np.any(np.asarray(msg.p)) or not k.any():
        return cdr
    msg.p = np.array([k[0], k[1], k[2], 0, k[3], k[4], k[5], 0, 0, 0, 1, 0], dtype=np.float64)
    if not np.any(np.asarray(msg.r)):
        msg.r = np.eye(3).ravel()
    return serialize_ros2(msg, "sensor_msgs/msg/CameraInfo")


def frame_cloud(
    frame: DepthFrame, *, voxel_m: float | None = None
) -> tuple[bytes, int, float, float]:
    """Return (PointCloud2 CDR, point count, min z, max z) of one depth frame.

    Points in the depth optical frame, coloured through the extrinsics when the frame has
    colour, thinned to one point per voxel when ``voxel_m`` is given.
    """
    from afford_logs.io.mcap_out import encode_pointcloud2

    points, _ = deproject(frame.depth_m, frame.intrinsics)
    rgb = None
    if frame.color is not None and frame.color_intrinsics is not None:
        rgb = colorize(
            points,
            color=frame.color,
            color_intrinsics=frame.color_intrinsics,
            T_color_depth=frame.T_color_depth,
        )
    if voxel_m:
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


def _ordered_map(
    fn: Callable[[DepthFrame], _T], items: Iterator[DepthFrame], *, workers: int
) -> Iterator[tuple[DepthFrame, _T]]:
    """Yield ``(item, fn(item))`` in input order, ``fn`` running on a few threads.

    numpy releases the GIL on whole-frame array work, so cloud building overlaps with reading
    and writing on the main thread. At most ``2 * workers`` frames are in flight.
    """
    if workers <= 0:
        for item in items:
            yield item, fn(item)
        return
    pending: deque[tuple[DepthFrame, Future[_T]]] = deque()
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="afford-cloud") as pool:
        for item in items:
            pending.append((item, pool.submit(fn, item)))
            if len(pending) >= 2 * workers:
                done, fut = pending.popleft()
                yield done, fut.result()
        while pending:
            done, fut = pending.popleft()
            yield done, fut.result()


def _cloud_messages(
    frames: Iterator[DepthFrame],
    *,
    specs: dict[str, Any],
    voxel_m: float | None,
    write_depth_info: bool,
    color_info_written: set[str],
    stats: dict[str, Any],
    workers: int,
) -> Iterator[_Out]:
    from afford_logs.io.mcap_out import CAMERA_INFO_MSGDEF, POINTCLOUD2_MSGDEF, encode_camera_info

    build = partial(frame_cloud, voxel_m=voxel_m)
    for frame, (cdr, n, z_min, z_max) in _ordered_map(build, frames, workers=workers):
        spec = specs[frame.topic]
        t = frame.log_time_ns
        stats["frames"] += 1
        stats["points"] += n
        stats["z_min"] = min(stats["z_min"], z_min)
        stats["z_max"] = max(stats["z_max"], z_max)
        if write_depth_info:
            info = encode_camera_info(
                frame.intrinsics, frame_id=frame.frame_id, stamp_ns=frame.stamp_ns
            )
            yield _Out(
                t, 1, spec.camera_info_out, "sensor_msgs/msg/CameraInfo", info, CAMERA_INFO_MSGDEF
            )
        color_info_topic = (
            spec.color_topic.rsplit("/image/data", 1)[0] + "/camera_info"
            if spec.color_topic
            else None
        )
        if (
            color_info_topic
            and color_info_topic in color_info_written
            and frame.color_intrinsics is not None
            and frame.color_frame_id
        ):
            color_info_written.discard(color_info_topic)  # once: it is static
            info = encode_camera_info(
                frame.color_intrinsics, frame_id=frame.color_frame_id, stamp_ns=frame.stamp_ns
            )
            yield _Out(
                t, 1, color_info_topic, "sensor_msgs/msg/CameraInfo", info, CAMERA_INFO_MSGDEF
            )
        yield _Out(t, 2, spec.points_topic, "sensor_msgs/msg/PointCloud2", cdr, POINTCLOUD2_MSGDEF)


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
) -> dict[str, Any]:
    """Convert a recording into an MCAP (ROS 2 profile, CDR, ros2msg schemas).

    Per depth stream: a PointCloud2 (x, y, z float32, packed ``rgb`` when colour is known) on
    ``StreamSpec.points_topic`` and a ROS 2 CameraInfo; ``/tf_static`` with the depth -> colour
    extrinsics; unless ``points_only`` every input message carried over as its ROS 2 type
    (CameraInfo with P filled from K where the SDK left it zero). ``start_ns`` / ``end_ns``:
    offsets from the recording start; ``stride``: every n-th frame. Log times and header
    stamps are preserved. ``workers``: threads building clouds (default
    :func:`default_workers`; 0 builds them on the calling thread). Returns a summary dict.

    Raises:
        RecordingError / LayoutError: bad input. OutputError: output exists, is the input,
        or is not an .mcap.
    """
    from afford_logs.atomic import atomic_output
    from afford_logs.io.bags import open_recording
    from afford_logs.io.mcap_out import (
        METADATA_NAME,
        TF_MESSAGE_MSGDEF,
        McapRos2Writer,
        encode_tf_message,
    )

    src, dst = Path(src), Path(dst)
    if dst.suffix.lower() != ".mcap":
        raise OutputError(f"output {dst} must end in .mcap")
    if stride < 1:
        raise RecordingError(f"--stride must be >= 1, got {stride}")
    if voxel_m is not None and voxel_m <= 0:
        raise RecordingError(f"--voxel must be > 0 metres, got {voxel_m}")
    started = time.perf_counter()
    stats: dict[str, Any] = {"frames": 0, "points": 0, "z_min": np.inf, "z_max": -np.inf}
    carried = 0
    with (
        open_recording(src, layout=layout, depth_topic=depth_topic, intrinsics=intrinsics) as rec,
        open_recording(
            src, layout=rec.layout, depth_topic=depth_topic, intrinsics=intrinsics
        ) as rec_msgs,
        atomic_output(dst, force=force, inputs=[src]) as tmp,
    ):
        if not rec.specs:
            raise RecordingError(f"{src} carries no depth images to convert")
        for spec in rec.specs:
            rec.intrinsics(spec.depth_topic)  # fail early (no camera_info) before writing
        topics = {t.topic for t in rec.topics}
        sdk = rec.from_sdk
        specs = {s.depth_topic: s for s in rec.specs}
        # SDK layouts (and recordings without camera_info) get a ROS 2 CameraInfo next to the
        # cloud; realsense-ros camera_info is carried (P filled where zero).
        write_depth_info = (
            points_only
            or sdk
            or any(s.info_topic is None or s.info_topic != s.camera_info_out for s in rec.specs)
        )
        color_info_written = {
            s.color_topic.rsplit("/image/data", 1)[0] + "/camera_info"
            for s in rec.specs
            if sdk and s.color_topic
        }
        total = _frame_total(rec, stride)
        frames = rec.depth_frames(
            stride=stride, start_ns=start_ns, end_ns=end_ns, topics=rec.depth_topics
        )
        frames = _progress(frames, total=total, enabled=progress, desc=f"converting {src.name}")
        clouds = _cloud_messages(
            frames,
            specs=specs,
            voxel_m=voxel_m,
            write_depth_info=write_depth_info,
            color_info_written=color_info_written if sdk else set(),
            stats=stats,
            workers=default_workers() if workers is None else workers,
        )
        with tmp.open("wb") as stream, McapRos2Writer(stream) as writer:
            meta = rec.afford_metadata(camera_info_written=True)
            if points_only:
                meta = {**meta, "streams": "[]", "points_only": "true"}
            writer.write_metadata(METADATA_NAME, meta)
            edges = _tf_edges(rec)
            # topics this run writes replace the input's (e.g. converting a convert output)
            generated = {s.points_topic for s in rec.specs} | set(color_info_written)
            if write_depth_info:
                generated |= {s.camera_info_out for s in rec.specs}
            if edges and (points_only or "/tf_static" not in topics):
                generated.add("/tf_static")
                t0 = rec.start_ns
                cdr = encode_tf_message(edges, stamp_ns=0)
                writer.write(
                    topic="/tf_static",
                    msgtype="tf2_msgs/msg/TFMessage",
                    cdr=cdr,
                    log_time_ns=t0,
                    msgdef=TF_MESSAGE_MSGDEF,
                )
            if points_only:
                streams: Iterator[_Out] = clouds
            else:
                streams = heapq.merge(
                    _carried(rec_msgs, start_ns, end_ns, skip=generated),
                    clouds,
                    key=lambda o: (o.log_time_ns, o.order),
                )
            for out in streams:
                writer.write(
                    topic=out.topic,
                    msgtype=out.msgtype,
                    cdr=out.cdr,
                    log_time_ns=out.log_time_ns,
                    msgdef=out.msgdef,
                )
                carried += out.order == 0
        if stats["frames"] == 0:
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
        "frames": stats["frames"],
        "points_per_frame": stats["points"] / max(stats["frames"], 1),
        "z_range_m": [stats["z_min"], stats["z_max"]] if stats["points"] else None,
        "messages_carried": carried,
        "wall_s": wall,
        "fps": stats["frames"] / wall if wall > 0 else None,
    }


def _carried(
    rec: Any, start_ns: int | None, end_ns: int | None, *, skip: set[str]
) -> Iterator[_Out]:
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
        cdr = msg.cdr
        if msg.msgtype == "sensor_msgs/msg/CameraInfo":
            cdr = _fix_camera_info(cdr)
        yield _Out(msg.log_time_ns, 0, msg.topic, msg.msgtype, cdr, msg.msgdef)


def _tf_edges(rec: Any) -> list[tuple[str, str, np.ndarray]]:
    """Return (parent, child, T_parent_child) per stream: the colour frame in the depth frame."""
    edges = []
    for spec in rec.specs:
        frames = rec.depth_frames(topics=[spec.depth_topic], end_ns=None)
        first = next(frames, None)
        frames.close()
        if first is None or first.T_color_depth is None or not first.color_frame_id:
            continue
        T = np.linalg.inv(np.asarray(first.T_color_depth, dtype=np.float64))
        edges.append((first.frame_id, first.color_frame_id, T))
    return edges


def _frame_total(rec: Any, stride: int) -> int | None:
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
