"""view_recording on infer-like and convert-like MCAPs, read back with Rerun's own tools."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from frame_predictions import make_prediction

from afford_logs.errors import OutputError, RecordingError
from afford_logs.io.afford_msgs import (
    FRAME_MSGTYPE,
    encode_frame,
    encode_points,
    frame_msgdef,
)
from afford_logs.io.mcap_out import McapRos2Writer
from afford_logs.io.pointcloud2 import encode_pointcloud2
from afford_logs.io.ros_msgs import encode_camera_info, encode_image, encode_tf_message
from afford_logs.types import Intrinsics
from afford_logs.viz import view_recording

LABELS = ["grasp", "pour", "none"]
W, H = 64, 48
INTR = Intrinsics(width=W, height=H, fx=50.0, fy=50.0, cx=32.0, cy=24.0)
DEPTH_FRAME = "camera_depth_optical_frame"
COLOR_FRAME = "camera_color_optical_frame"
T_DEPTH_COLOR = np.eye(4)
T_DEPTH_COLOR[0, 3] = 0.015  # colour camera 15 mm to the right of the depth camera


def _depth(frame: int) -> np.ndarray:
    """A floor at 1.2 m with a box 0.8 m away that moves right by one pixel per frame."""
    d = np.full((H, W), 1200, np.uint16)
    d[10:30, 10 + frame : 30 + frame] = 800
    d[0, 0] = 0  # one invalid pixel
    return d


def _cloud(depth_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    v, u = np.nonzero(depth_mm)
    z = depth_mm[v, u].astype(np.float32) / 1000.0
    pts = np.stack([(u - INTR.cx) * z / INTR.fx, (v - INTR.cy) * z / INTR.fy, z], axis=1)
    return pts.astype(np.float32), (v * W + u).astype(np.int64)


def _write_inputs(w: McapRos2Writer, *, frame: int, t_ns: int, with_cloud: bool) -> None:
    depth = _depth(frame)
    color = np.zeros((H, W, 3), np.uint8)
    color[..., 0] = 200
    for topic, intr, fid in (
        ("/camera/depth/camera_info", INTR, DEPTH_FRAME),
        ("/camera/color/camera_info", INTR, COLOR_FRAME),
    ):
        w.write(
            topic=topic,
            msgtype="sensor_msgs/msg/CameraInfo",
            cdr=encode_camera_info(intr, frame_id=fid, stamp_ns=t_ns),
            log_time_ns=t_ns,
        )
    w.write(
        topic="/camera/depth/image_rect_raw",
        msgtype="sensor_msgs/msg/Image",
        cdr=encode_image(depth, encoding="16UC1", frame_id=DEPTH_FRAME, stamp_ns=t_ns),
        log_time_ns=t_ns,
    )
    w.write(
        topic="/camera/color/image_raw",
        msgtype="sensor_msgs/msg/Image",
        cdr=encode_image(color, encoding="rgb8", frame_id=COLOR_FRAME, stamp_ns=t_ns),
        log_time_ns=t_ns + 2_000_000,  # colour 2 ms after depth, as RealSense does
    )
    if with_cloud:
        pts, _ = _cloud(depth)
        rgb = np.tile(np.array([[10, 20, 30]], np.uint8), (len(pts), 1))
        w.write(
            topic="/camera/depth/points",
            msgtype="sensor_msgs/msg/PointCloud2",
            cdr=encode_pointcloud2(points=pts, frame_id=DEPTH_FRAME, stamp_ns=t_ns, rgb=rgb),
            log_time_ns=t_ns,
        )


def _write_tf(w: McapRos2Writer) -> None:
    w.write(
        topic="/tf_static",
        msgtype="tf2_msgs/msg/TFMessage",
        cdr=encode_tf_message([(DEPTH_FRAME, COLOR_FRAME, T_DEPTH_COLOR)], stamp_ns=0),
        log_time_ns=0,
    )


def write_convert_like(path: Path, *, frames: int) -> Path:
    """An MCAP with the channels `convert` writes: clouds, images, camera_info, tf_static."""
    with path.open("wb") as f, McapRos2Writer(f) as w:
        _write_tf(w)
        for i in range(frames):
            _write_inputs(w, frame=i, t_ns=i * 33_333_333, with_cloud=True)
        w.write_metadata(
            "afford-logs",
            {
                "streams": json.dumps(
                    [{"depth_topic": "/camera/depth/image_rect_raw", "depth_scale": 0.001}]
                )
            },
        )
    return path


def write_infer_like(path: Path, *, frames: int, labels: list[str] = LABELS) -> Path:
    """An MCAP with the channels `infer` writes: the inputs + /afford/points + /afford/frame."""
    rng = np.random.default_rng(0)
    with path.open("wb") as f, McapRos2Writer(f) as w:
        _write_tf(w)
        for i in range(frames):
            t = 1_700_000_000_000_000_000 + i * 33_333_333  # wall clock, as realsense-ros
            _write_inputs(w, frame=i, t_ns=t, with_cloud=False)
            pts, pix = _cloud(_depth(i))
            oid = np.where(pts[:, 2] < 1.0, 1, 0).astype(np.uint16)
            oid[(oid == 1) & (pix % W >= 20 + i)] = 2  # two objects: left and right half of the box
            obj = oid > 0
            scores = rng.dirichlet(np.ones(len(labels)), len(pts)).astype(np.float32)
            scores[obj, 0] += 1.0  # mostly "grasp" on objects
            scores /= scores.sum(axis=1, keepdims=True)
            pred = make_prediction(
                points=pts[obj],
                object_ids=oid[obj],
                scores=scores[obj],
                labels=labels,
                frame_index=i,
                stamp_ns=t,
                log_time_ns=t,
                frame_id=DEPTH_FRAME,
                pixel_index=pix[obj],
                timings_ms={"localize": 5.0 + i, "model": 20.0},
            )
            w.write(
                topic="/afford/points",
                msgtype="sensor_msgs/msg/PointCloud2",
                cdr=encode_points(pred),
                log_time_ns=t,
            )
            w.write(
                topic="/afford/frame",
                msgtype=FRAME_MSGTYPE,
                cdr=encode_frame(pred),
                log_time_ns=t,
                msgdef=frame_msgdef(),
            )
    return path


def _count(path: Path, topic: str) -> int:
    from afford_logs.io.mcap_in import list_channels

    return next(c.count for c in list_channels(path) if c.topic == topic)


@pytest.fixture(scope="module")
def infer_mcap(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_infer_like(tmp_path_factory.mktemp("infer") / "run-afford.mcap", frames=5)


@pytest.fixture(scope="module")
def convert_mcap(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_convert_like(tmp_path_factory.mktemp("convert") / "run.mcap", frames=4)


def test_view_infer_output_reads_back_with_rerun(infer_mcap: Path, tmp_path: Path) -> None:
    from viz_rrd_helpers import blueprint_views, read_rrd

    out = tmp_path / "run.rrd"
    summary = view_recording(src=infer_mcap, save=out, progress=False)
    n = _count(infer_mcap, "/afford/points")
    assert summary["frames"] == n == 5
    assert summary["kind"] == "infer" and summary["labels"] == LABELS
    rrd = read_rrd(out)
    for entity in (
        "/world/objects/points",
        "/world/objects/boxes",
        "/world/camera/depth/image",
        "/world/camera/color/image",
        "/timings/model",
        *(f"/world/scores/{label}" for label in LABELS),
    ):
        assert entity in rrd, f"{entity} missing from the .rrd"
        assert rrd[entity]["frames"] == list(range(n)), entity
    # one static class table naming the query labels in order, with their colours
    (context,) = rrd["/world"]["AnnotationContext:context"][0]
    assert [c["class_description"]["info"]["label"] for c in context] == LABELS
    assert rrd["/world"]["static"] and rrd["/world/camera/depth"]["static"]
    class_ids = np.concatenate(
        [np.asarray(r) for r in rrd["/world/objects/points"]["Points3D:class_ids"]]
    )
    assert class_ids.size > 0 and class_ids.max() < len(LABELS)
    assert (class_ids == 0).mean() > 0.8  # the writer made "grasp" the most likely label
    labels = rrd["/world/objects/boxes"]["Boxes3D:labels"][0]
    assert sorted(labels)[0].startswith("#1 grasp ") and labels[1].startswith("#2 grasp ")
    # the recording's own wall-clock log time is a timestamp timeline
    assert rrd["/world/objects/points"]["time_type"] == "timestamp[ns]"
    assert rrd["/world/objects/points"]["time_ns"][0] == 1_700_000_000_000_000_000
    # the colour camera sits where tf_static puts it
    (translation,) = rrd["/world/camera/color"]["Transform3D:translation"]
    assert translation[0] == pytest.approx([0.015, 0.0, 0.0], abs=1e-6)
    # no raw cloud in an infer output of a bag: the depth image is shown in 3D instead
    assert "/world/cloud" not in rrd
    assert blueprint_views(out) == {
        "affordances": "3D",
        "score: grasp": "3D",
        "score: pour": "3D",
        "score: none": "3D",
        "colour": "2D",
        "depth": "2D",
        "milliseconds per stage": "TimeSeries",
    }


def test_view_output_verifies_with_rerun_cli(infer_mcap: Path, tmp_path: Path) -> None:
    from viz_rrd_helpers import rerun_cli

    out = view_recording(src=infer_mcap, save=tmp_path / "v.rrd", progress=False)["rrd"]
    proc = rerun_cli("rrd", "verify", out)
    assert proc.returncode == 0, proc.stderr[-2000:]
    stats = rerun_cli("rrd", "stats", out)
    assert stats.returncode == 0 and "/world/objects/boxes" in stats.stdout


def test_view_convert_output(convert_mcap: Path, tmp_path: Path) -> None:
    from viz_rrd_helpers import blueprint_views, read_rrd

    out = tmp_path / "conv.rrd"
    summary = view_recording(src=convert_mcap, save=out, progress=False)
    assert summary["kind"] == "convert" and summary["primary"] == "/camera/depth/points"
    n = _count(convert_mcap, "/camera/depth/points")
    assert summary["frames"] == n == 4
    rrd = read_rrd(out)
    assert rrd["/world/cloud"]["frames"] == list(range(n))
    assert rrd["/world/camera/color/image"]["frames"] == list(range(n))
    assert "/world/objects/points" not in rrd
    # a convert output has no predictions: no score tabs, no timing plot
    assert blueprint_views(out) == {"affordances": "3D", "colour": "2D", "depth": "2D"}
    # packed rgb carried into point colours (0xRRGGBBAA)
    colors = np.asarray(rrd["/world/cloud"]["Points3D:colors"][0], np.uint32)
    assert np.all(colors == (10 << 24 | 20 << 16 | 30 << 8 | 255))
    positions = np.asarray(rrd["/world/cloud"]["Points3D:positions"][0])
    assert len(positions) == W * H - 1  # every valid pixel, none lost


def test_max_frames(infer_mcap: Path, tmp_path: Path) -> None:
    from viz_rrd_helpers import read_rrd

    out = tmp_path / "two.rrd"
    assert view_recording(src=infer_mcap, save=out, max_frames=2, progress=False)["frames"] == 2
    assert read_rrd(out)["/world/objects/points"]["frames"] == [0, 1]


def test_bad_inputs(tmp_path: Path, infer_mcap: Path) -> None:
    text = tmp_path / "notes.mcap"
    text.write_text("not an mcap")
    with pytest.raises(RecordingError, match="not an MCAP"):
        view_recording(src=text, save=tmp_path / "a.rrd", progress=False)
    images_only = tmp_path / "images.mcap"
    with images_only.open("wb") as f, McapRos2Writer(f) as w:
        _write_inputs(w, frame=0, t_ns=0, with_cloud=False)
    with pytest.raises(RecordingError, match="no PointCloud2"):
        view_recording(src=images_only, save=tmp_path / "b.rrd", progress=False)
    truncated = tmp_path / "cut.mcap"
    truncated.write_bytes(infer_mcap.read_bytes()[: infer_mcap.stat().st_size // 2])
    with pytest.raises(RecordingError):
        view_recording(src=truncated, save=tmp_path / "c.rrd", progress=False)
    assert not (tmp_path / "c.rrd").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".partial")]
    existing = tmp_path / "exists.rrd"
    existing.write_bytes(b"keep")
    with pytest.raises(OutputError, match="exists"):
        view_recording(src=infer_mcap, save=existing, progress=False)
    assert existing.read_bytes() == b"keep"
    with pytest.raises(OutputError, match="exactly one"):
        view_recording(src=infer_mcap, save=existing, serve=True, progress=False)


def test_spawn_without_display_is_a_clear_error(
    infer_mcap: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    if not sys.platform.startswith("linux"):
        pytest.skip("display detection is Linux-only")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(OutputError, match="display"):
        view_recording(src=infer_mcap, spawn=True, progress=False)


def _connect_other_interface(port: int) -> str:
    """Try the port on this machine's non-loopback address: 'refused' when bound to 127.0.0.1."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("10.255.255.255", 1))  # no packet is sent; picks the outgoing interface
            ip = s.getsockname()[0]
        except OSError:
            return "no other interface"
    if ip.startswith("127.") or ip == "0.0.0.0":
        return "no other interface"
    with socket.socket() as c:
        c.settimeout(2)
        try:
            c.connect((ip, port))
        except OSError:
            return "refused"
    return f"accepted on {ip}"


def test_serve_binds_localhost_only(infer_mcap: Path) -> None:
    """--serve hosts the web viewer on 127.0.0.1; the address is handed out, then we stop it."""
    import socket
    import threading
    import urllib.request

    def free_port() -> int:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            return int(s.getsockname()[1])

    web, grpc = free_port(), free_port()
    seen: dict[str, str] = {}

    def on_serve(url: str) -> None:
        seen["url"] = url
        with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=10) as resp:
            seen["status"] = str(resp.status)
        seen["other_interface"] = _connect_other_interface(web)
        raise KeyboardInterrupt  # what Ctrl-C does: view stops the server and returns

    thread_error: list[BaseException] = []

    def run() -> None:
        try:
            view_recording(
                src=infer_mcap,
                serve=True,
                web_port=web,
                grpc_port=grpc,
                progress=False,
                on_serve=on_serve,
            )
        except BaseException as err:  # noqa: BLE001 - reported to the test below
            thread_error.append(err)

    t = threading.Thread(target=run)
    t.start()
    t.join(timeout=40)
    assert not t.is_alive() and not thread_error, thread_error
    assert seen["status"] == "200"
    assert seen["url"].startswith(f"http://127.0.0.1:{web}/")
    assert seen["other_interface"] in ("refused", "no other interface")
    # the server stopped with view (no orphaned rerun process keeps the port)
    with socket.socket() as s:
        assert s.connect_ex(("127.0.0.1", web)) != 0


@pytest.mark.parametrize(
    ("layout", "points_only"), [("realsense-ros1", False), ("sdk-bag", False), ("sdk-bag", True)]
)
def test_view_output_of_the_real_convert_pipeline(
    tmp_path: Path, layout: str, points_only: bool
) -> None:
    """A recording written by io.writers, converted by convert.convert_recording, then viewed."""
    from depth_frames import depth_frame
    from viz_rrd_helpers import blueprint_views, read_rrd

    from afford_logs.convert import convert_recording
    from afford_logs.io.writers import write_recording

    T_color_depth = np.linalg.inv(T_DEPTH_COLOR)
    frames = [
        depth_frame(
            i,
            _depth(i).astype(np.float32) / 1000.0,
            INTR,
            stamp0_ns=1_000_000_000,
            frame_id=DEPTH_FRAME,
            color=np.full((H, W, 3), (200, 40, 40), np.uint8),
            color_intrinsics=INTR,
            T_color_depth=T_color_depth,
        )
        for i in range(3)
    ]
    rec = tmp_path / "rec.bag"
    write_recording(rec, layout=layout, frames=frames, progress=False)
    mcap = tmp_path / "rec.mcap"
    convert_recording(src=rec, dst=mcap, points_only=points_only, progress=False)
    out = tmp_path / "rec.rrd"
    summary = view_recording(src=mcap, save=out, progress=False)
    assert summary["frames"] == 3 and summary["kind"] == "convert"
    rrd = read_rrd(out)
    assert rrd["/world/cloud"]["frames"] == [0, 1, 2]
    if points_only:  # clouds only: no images, and no empty image views in the layout
        assert not [e for e in rrd if e.startswith("/world/camera")]
        assert blueprint_views(out) == {"affordances": "3D"}
        return
    assert rrd["/world/camera/depth/image"]["frames"] == [0, 1, 2]
    assert rrd["/world/camera/color/image"]["frames"] == [0, 1, 2]
    # depth read back in metres: the box at 0.8 m and the floor at 1.2 m
    positions = np.asarray(rrd["/world/cloud"]["Points3D:positions"][0])
    assert len(positions) == W * H - 1
    assert sorted(np.unique(np.round(positions[:, 2], 3))) == [0.8, 1.2]
    # colour camera placed by the recording's extrinsics, 15 mm to the right
    (translation,) = rrd["/world/camera/color"]["Transform3D:translation"]
    assert translation[0] == pytest.approx([0.015, 0.0, 0.0], abs=1e-5)
    colors = np.asarray(rrd["/world/cloud"]["Points3D:colors"][0], np.uint32)
    assert np.all(colors[colors != (150 << 24 | 150 << 16 | 150 << 8 | 255)] >> 24 == 200)


def test_rerun_reads_the_mcap_directly(infer_mcap: Path, tmp_path: Path) -> None:
    """`rerun file.mcap` works without afford-logs: Rerun's own MCAP importer converts it."""
    from viz_rrd_helpers import read_rrd, rerun_cli

    out = tmp_path / "direct.rrd"
    proc = rerun_cli("mcap", "convert", str(infer_mcap), "-o", str(out))
    assert proc.returncode == 0, proc.stderr[-2000:]
    entities = read_rrd(out)
    assert {"/afford/points", "/afford/frame", "/camera/depth/image_rect_raw"} <= set(entities)
