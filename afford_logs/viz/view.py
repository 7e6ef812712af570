"""``view_recording``: an MCAP written by ``infer`` or ``convert``, shown in Rerun.

One pass over the file in log-time order. The frames are the messages of the primary cloud
(``/afford/points`` for an infer output, else the first PointCloud2 topic); every other message
(images, other clouds, ``/afford/frame``) joins the frame nearest to it in log time. Cameras
come from CameraInfo, their poses from tf / tf_static, so the colour image sits where the
colour camera is.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Generator, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.errors import OutputError, RecordingError
from afford_logs.io import mcap_in
from afford_logs.io.afford_msgs import (
    FRAME_MSGTYPE,
    FRAME_TOPIC,
    POINTS_TOPIC,
    decode_prediction,
    label_field_names,
)
from afford_logs.io.images import image_arrays
from afford_logs.io.layouts import is_depth_units_topic
from afford_logs.io.pointcloud2 import POINTCLOUD2, cloud_array_from_msg, cloud_xyz, unpack_rgb
from afford_logs.io.ros_msgs import (
    CAMERA_INFO,
    IMAGE,
    TF_MESSAGE,
    intrinsics_from_camera_info,
    lookup_transform,
    tf_edges,
)
from afford_logs.types import Intrinsics
from afford_logs.viz import live
from afford_logs.viz.log import GREY
from afford_logs.viz.rerun_binary import rerun_executable

_DECODE = (POINTCLOUD2, IMAGE, CAMERA_INFO, TF_MESSAGE, FRAME_MSGTYPE, "std_msgs/msg/Float32")


@dataclass
class _Group:
    """The messages of one frame: the primary cloud and the latest message of every other topic."""

    primary: mcap_in.McapMessage
    others: dict[str, mcap_in.McapMessage] = field(default_factory=dict)


@dataclass
class _Scene:
    """State that outlives a frame: cameras, transforms, depth units."""

    camera_infos: dict[str, tuple[str, Intrinsics]] = field(default_factory=dict)
    tf: dict[tuple[str, str], NDArray[np.float64]] = field(default_factory=dict)
    depth_scale: float = 0.001
    depth_scales: dict[str, float] = field(default_factory=dict)
    info_topics: dict[str, str] = field(default_factory=dict)  # image topic -> CameraInfo topic
    depth_topic: str | None = None
    color_topic: str | None = None


def _group_frames(
    messages: Iterator[mcap_in.McapMessage], *, primary: str, scene: _Scene
) -> Generator[_Group, None, None]:
    """Group a log-time ordered stream into frames around the ``primary`` topic's messages."""
    current: _Group | None = None
    pending: list[mcap_in.McapMessage] = []
    for m in messages:
        if m.msgtype == CAMERA_INFO and m.msg is not None:
            intr = intrinsics_from_camera_info(m.msg)
            if intr is not None:  # a CameraInfo without a focal length places no camera
                scene.camera_infos[m.topic] = (m.msg.header.frame_id.lstrip("/"), intr)
            continue
        if m.msgtype == TF_MESSAGE and m.msg is not None:
            for parent, child, T in tf_edges(m.msg):
                scene.tf[(parent, child)] = T
            continue
        if m.msgtype == "std_msgs/msg/Float32" and is_depth_units_topic(m.topic):
            if m.msg is not None and float(m.msg.data) > 0:
                scene.depth_scale = float(m.msg.data)
            continue
        if m.topic == primary:
            if current is not None:
                t0 = current.primary.log_time_ns
                later = []
                for p in pending:  # nearest frame in log time; ties go to the earlier frame
                    if p.log_time_ns - t0 <= m.log_time_ns - p.log_time_ns:
                        current.others[p.topic] = p
                    else:
                        later.append(p)
                yield current
                pending = later
            current = _Group(primary=m)
            for p in pending:
                current.others[p.topic] = p
            pending = []
        elif m.msg is not None:
            pending.append(m)
    if current is not None:
        for p in pending:
            current.others[p.topic] = p
        yield current


def _camera_info_for(
    scene: _Scene, image_topic: str, frame_id: str
) -> tuple[str, Intrinsics] | None:
    """Return (frame_id, intrinsics) of an image: the CameraInfo the output's metadata names,
    else one with the image's frame_id, else the one whose topic shares the longest prefix.
    """
    named = scene.info_topics.get(image_topic)
    if named in scene.camera_infos:
        return scene.camera_infos[named]
    same = [info for info in scene.camera_infos.values() if frame_id and info[0] == frame_id]
    if same:
        return same[0]
    best, best_len = None, -1
    for topic, info in sorted(scene.camera_infos.items()):
        n = len(os.path.commonprefix([topic, image_topic]))
        if n > best_len:
            best, best_len = info, n
    return best


def _pick_primary(channels: Sequence[mcap_in.ChannelInfo], src: Path) -> tuple[str, bool]:
    """Return the topic whose messages are the frames, and whether the file is an infer output."""
    clouds = [c for c in channels if c.msgtype == POINTCLOUD2 and c.count > 0]
    if any(c.topic == POINTS_TOPIC for c in clouds):
        return POINTS_TOPIC, True
    if not clouds:
        listed = ", ".join(f"{c.topic} ({c.msgtype})" for c in channels[:6]) or "no channels"
        raise RecordingError(
            f"{src} has no PointCloud2 clouds ({listed}); view shows outputs of "
            "`afford-logs convert` or `afford-logs infer`"
        )
    points = [c for c in clouds if c.topic.endswith("points")]
    return (points or clouds)[0].topic, False


def _first_frame(src: Path, channels: Sequence[mcap_in.ChannelInfo]) -> Any | None:
    """Return the first /afford/frame message of an infer output (it names the labels)."""
    if not any(c.topic == FRAME_TOPIC and c.count > 0 for c in channels):
        return None
    for m in mcap_in.read_messages(src, decode=_DECODE, topics=[FRAME_TOPIC]):
        return m.msg
    return None


def view_recording(
    *,
    src: str | Path,
    save: str | Path | None = None,
    spawn: bool = False,
    serve: bool = False,
    connect: str | None = None,
    max_frames: int | None = None,
    force: bool = False,
    web_port: int = 9090,
    grpc_port: int = 9876,
    progress: bool = True,
    on_serve: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Show an ``infer`` or ``convert`` output MCAP in Rerun.

    Exactly one of ``save`` (write an ``.rrd``, headless), ``spawn`` (stream to a native viewer),
    ``serve`` (host the web viewer on 127.0.0.1 and block until interrupted; ``on_serve`` gets
    the address) or ``connect`` (stream to a running viewer: a port, ``HOST:PORT`` or Rerun URL,
    "" for Rerun's default) is used. Returns ``{"frames", "labels", "primary", "kind",
    "seconds", "rrd", "viewer"}`` (``viewer``: the gRPC URL streamed to, or None).
    """
    from afford_logs.viz.logger import RerunLogger

    src = Path(src)
    _check_options(
        src=src, save=save, spawn=spawn, serve=serve, connect=connect, max_frames=max_frames
    )
    plan = _plan(src, max_frames=max_frames)
    t_start = time.perf_counter()
    with contextlib.ExitStack() as outer:
        rrd: Path | None
        if serve:
            tmpdir = Path(outer.enter_context(tempfile.TemporaryDirectory(prefix="afford-view-")))
            rrd = tmpdir / f"{src.stem}.rrd"
        else:
            rrd = Path(save) if save is not None else None
        logger = RerunLogger(
            plan.labels, rrd, recording_name=src.name, force=force, spawn=spawn, connect=connect
        )
        with logger:
            frames = _log_frames(logger, src, plan, progress=progress)
        if logger.stream_error:
            raise OutputError(f"view: {logger.stream_error}")
        summary: dict[str, Any] = {
            "frames": frames,
            "labels": plan.labels if plan.is_infer else [],
            "primary": plan.primary,
            "kind": "infer" if plan.is_infer else "convert",
            "seconds": time.perf_counter() - t_start,
            "rrd": str(save) if save is not None else None,
            "viewer": logger.url,
        }
        if serve:
            assert rrd is not None
            _serve(rrd, web_port=web_port, grpc_port=grpc_port, on_serve=on_serve)
    return summary


@dataclass(frozen=True)
class _Plan:
    """What the channels of an output say about how to show it."""

    primary: str  # the topic whose messages are the frames
    is_infer: bool
    labels: list[str]
    label_fields: list[str]  # the PointCloud2 field of each label's score
    raw_clouds: list[str]  # other clouds (the scene around the objects)
    frames: int  # frames to show


def _plan(src: Path, *, max_frames: int | None) -> _Plan:
    channels = mcap_in.list_channels(src)
    primary, is_infer = _pick_primary(channels, src)
    first = _first_frame(src, channels) if is_infer else None
    if is_infer and (first is None or not first.labels):
        raise RecordingError(
            f"{src} has {POINTS_TOPIC} but no {FRAME_TOPIC} with labels; "
            "was it written by afford-logs infer?"
        )
    labels = list(first.labels) if first is not None else ["none"]
    label_fields = (
        list(first.label_fields)
        if first is not None and len(first.label_fields) == len(labels)
        else label_field_names(labels)
    )
    raw_clouds = [
        c.topic for c in channels if c.msgtype == POINTCLOUD2 and c.topic != primary and c.count > 0
    ]
    n_total = next(c.count for c in channels if c.topic == primary)
    n_frames = min(n_total, max_frames) if max_frames is not None else n_total
    return _Plan(primary, is_infer, labels, label_fields, raw_clouds, n_frames)


def _log_frames(logger: Any, src: Path, plan: _Plan, *, progress: bool) -> int:
    """Log the first ``plan.frames`` frames of ``src``; return how many were logged."""
    metadata = mcap_in.read_metadata(src)
    scene = _Scene(
        depth_scales=mcap_in.depth_scales(metadata),
        info_topics=mcap_in.camera_info_topics(metadata),
    )
    frames = 0
    with contextlib.ExitStack() as stack:
        bar = stack.enter_context(_progress(total=plan.frames, enabled=progress))
        groups = _group_frames(
            mcap_in.read_messages(src, decode=_DECODE), primary=plan.primary, scene=scene
        )
        stack.callback(groups.close)
        for index, group in enumerate(groups):
            if index >= plan.frames:
                break
            _log_group(logger, group, index=index, scene=scene, plan=plan)
            frames += 1
            bar.update(1)
    return frames


def _check_options(
    *,
    src: Path,
    save: str | Path | None,
    spawn: bool,
    serve: bool,
    connect: str | None,
    max_frames: int | None,
) -> None:
    """Refuse bad options before reading anything: exactly one output, and a usable one."""
    if max_frames is not None and max_frames < 1:
        raise OutputError(f"--max-frames must be at least 1, got {max_frames}")
    if sum([save is not None, spawn, serve, connect is not None]) != 1:
        raise OutputError(
            "view needs exactly one of --save OUT.rrd, --spawn, --serve or --connect [ADDR]"
        )
    live.check_live(connect=connect, spawn=spawn)
    if save is not None and Path(save).resolve() == src.resolve():
        raise OutputError(f"output {save} is the input; choose another .rrd path")


def _serve(
    rrd: Path, *, web_port: int, grpc_port: int, on_serve: Callable[[str], None] | None
) -> None:
    """Host ``rrd`` in the web viewer on 127.0.0.1 until interrupted (the rerun CLI does it)."""
    # Written to a temporary folder by the caller; the server keeps it open while it runs.
    cmd = [
        *rerun_executable(),
        "--serve-web",
        "--bind",
        "127.0.0.1",
        "--web-viewer-port",
        str(web_port),
        "--port",
        str(grpc_port),
        str(rrd),
    ]
    proxy = f"rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc_port}%2Fproxy"
    url = f"http://127.0.0.1:{web_port}/?url={proxy}"
    # stderr to a file: a pipe nobody reads would fill up and stall the server
    log_path = rrd.with_suffix(".log")
    with _sigterm_as_interrupt():
        with log_path.open("wb") as log_file:
            proc = subprocess.Popen(
                cmd,
                stdout=subprocess.DEVNULL,
                stderr=log_file,
                start_new_session=True,
                preexec_fn=_die_with_parent(),  # only prctl runs in the child
            )
        try:
            _wait_listening(proc, log_path, web_port=web_port, grpc_port=grpc_port)
            if on_serve is not None:
                on_serve(url)
            proc.wait()
        except KeyboardInterrupt:
            pass
        finally:
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(timeout=5)


def _die_with_parent() -> Callable[[], None] | None:
    """A ``preexec_fn`` that has Linux SIGTERM the server when view dies, however it dies.

    view stops the server on Ctrl-C, SIGTERM and errors; a SIGKILL (an out-of-memory kill, a
    CI runner giving up) would leave it running in its own session, holding its ports. Only
    ``prctl`` runs in the child (looked up here, before the fork). None off Linux.
    """
    if not sys.platform.startswith("linux"):
        return None
    import ctypes
    import os
    import signal

    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    parent = os.getpid()

    def set_parent_death_signal() -> None:
        prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
        if os.getppid() != parent:  # view died before the line above: nobody would send it
            os._exit(1)

    return set_parent_death_signal


def _wait_listening(
    proc: subprocess.Popen[bytes], log_path: Path, *, web_port: int, grpc_port: int
) -> None:
    """Return once the server listens on ``web_port``; OutputError when it exits or is slow."""
    deadline = time.monotonic() + 20.0
    while proc.poll() is None and time.monotonic() < deadline and not _listening(web_port):
        time.sleep(0.1)
    if proc.poll() is not None or not _listening(web_port):
        err = log_path.read_text(errors="replace").strip()
        last = err.splitlines()[-1] if err else f"exit code {proc.returncode}"
        raise OutputError(f"rerun web viewer did not start on ports {web_port}/{grpc_port}: {last}")


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """Make SIGTERM stop the server like Ctrl-C does (while serving, in the main thread).

    The rerun server runs in its own session (a Ctrl-C in the terminal reaches view, which
    stops it), so a plain SIGTERM to view (``kill``, a CI timeout) would otherwise leave it
    running, holding its ports.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers can only be set from the main thread
        return

    def interrupt(signum: int, frame: Any) -> None:
        from afford_logs.interrupts import Terminated

        raise Terminated(signum)  # a KeyboardInterrupt that says it was SIGTERM (exit 143)

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _listening(port: int) -> bool:
    import socket

    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


def _progress(*, total: int, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, unit="frame", desc="view", disable=not enabled, file=sys.stderr)


def _log_group(logger: Any, group: _Group, *, index: int, scene: _Scene, plan: _Plan) -> None:
    """Log one frame: images and cameras, the raw cloud, and for infer outputs the predictions."""
    prim = group.primary
    world = prim.msg.header.frame_id.lstrip("/")
    logger.start_frame(index=index, log_time_ns=prim.log_time_ns)
    raw = next((group.others[t] for t in plan.raw_clouds if t in group.others), None)
    objects = None
    if plan.is_infer:
        frame_msg = group.others.get(FRAME_TOPIC)
        pred = decode_prediction(
            prim.msg,
            frame_msg.msg if frame_msg is not None else None,
            log_time_ns=prim.log_time_ns,
            labels=plan.labels,
            label_fields=plan.label_fields,
        )
        obj = pred.object_ids > 0
        objects = pred.select(obj)
        if raw is None and not obj.all():
            logger.log_cloud(pred.points[~obj])  # background points carried in /afford/points
    else:
        raw = prim
    if raw is not None:
        rc = cloud_array_from_msg(raw.msg, topic=raw.topic)
        pts = cloud_xyz(rc, topic=raw.topic)
        keep = np.isfinite(pts).all(axis=1)
        rgb = None
        if "rgb" in (rc.dtype.names or ()):
            rgb = unpack_rgb(rc["rgb"])[keep]
            rgb[~rgb.any(axis=1)] = GREY  # packed 0: no colour known (outside the colour view)
        logger.log_cloud(pts[keep], rgb=rgb)
    if objects is not None:
        logger.log_prediction(objects)
    _log_images(logger, group, scene=scene, world=world)


def _log_images(logger: Any, group: _Group, *, scene: _Scene, world: str) -> None:
    """Log the frame's depth and colour images with their cameras (poses from tf)."""
    for topic, m in sorted(group.others.items()):
        if m.msgtype != IMAGE or "afford_gt" in topic:
            continue
        scale = scene.depth_scales.get(topic, scene.depth_scale)
        decoded = image_arrays(m.msg, topic=topic, depth_scale=scale)
        if decoded is None:
            continue
        kind, arr = decoded
        if kind == "depth":
            scene.depth_topic = scene.depth_topic or topic
            if topic != scene.depth_topic:
                continue
        else:
            scene.color_topic = scene.color_topic or topic
            if topic != scene.color_topic:
                continue
        image_frame = m.msg.header.frame_id.lstrip("/")
        info = _camera_info_for(scene, topic, image_frame)
        # SDK bags put a number in the image header's frame_id; CameraInfo names the frame
        frame_id = info[0] if info is not None and info[0] else image_frame
        edges = [(parent, child, T) for (parent, child), T in scene.tf.items()]
        T_world_cam = lookup_transform(edges, target=world, source=frame_id)
        if kind == "depth":
            if info is None:
                continue
            depth_intr = info[1]
            if (depth_intr.width, depth_intr.height) != (arr.shape[1], arr.shape[0]):
                continue
            logger.log_depth(arr, intrinsics=depth_intr, T_world_depth=T_world_cam)
        else:
            color_intr = info[1] if info is not None else None
            if color_intr is not None and (color_intr.width, color_intr.height) != (
                arr.shape[1],
                arr.shape[0],
            ):
                color_intr = None
            T_color_world = np.linalg.inv(T_world_cam) if T_world_cam is not None else None
            logger.log_color(arr, intrinsics=color_intr, T_color_depth=T_color_world)
