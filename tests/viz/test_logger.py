"""RerunLogger and the log_* helpers, read back with Rerun's chunk reader."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from depth_frames import depth_frame
from frame_predictions import make_prediction
from viz_rrd_helpers import read_rrd

from afford_logs.errors import AffordLogsError, OutputError
from afford_logs.labels import color_of
from afford_logs.types import DepthFrame, FramePrediction, Intrinsics, ObjectPrediction
from afford_logs.viz import RerunLogger

LABELS = ("grasp", "take a seat", "none")
INTR = Intrinsics(width=32, height=24, fx=30.0, fy=30.0, cx=16.0, cy=12.0)


def _frame(i: int, *, color: bool = True) -> DepthFrame:
    T = np.eye(4)
    T[0, 3] = -0.015  # colour camera 15 mm right of depth: points move left in its frame
    return depth_frame(
        i,
        np.full((24, 32), 1.0, np.float32),
        INTR,
        index=10 + i,
        topic="/device_0/sensor_0/Depth_0/image/data",
        frame_id="camera_depth_optical_frame",
        stamp_ns=5_000_000_000 + i,
        log_time_ns=i * 33_000_000,  # SDK bag clock: starts near zero
        color=np.full((24, 32, 3), 90, np.uint8) if color else None,
        color_intrinsics=INTR if color else None,
        T_color_depth=T if color else None,
    )


def _prediction(
    points: np.ndarray, object_ids: np.ndarray, scores: np.ndarray, **kw: object
) -> FramePrediction:
    return make_prediction(
        points=points, object_ids=object_ids, scores=scores, labels=LABELS, frame_id="cam", **kw
    )


def _objects(rng: np.random.Generator) -> FramePrediction:
    pts = rng.normal(size=(300, 3)).astype(np.float32)
    oid = np.repeat([3, 7], 150)
    scores = np.full((300, 3), 0.1, np.float32)
    scores[:150, 0] = 0.8  # object 3: grasp
    scores[150:250, 2] = 0.8  # object 7: mostly none, then "take a seat"
    scores[250:, 1] = 0.8
    scores /= scores.sum(axis=1, keepdims=True)
    pred = _prediction(pts, oid, scores, timings_ms={"localize": 4.0, "model": 30.0})
    return dataclasses.replace(pred, objects=())  # no object list: boxes from the points


def test_logger_writes_frames_cameras_and_labels(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    out = tmp_path / "run.rrd"
    with RerunLogger(LABELS, out) as rlog:
        for i in range(3):
            frame = _frame(i)
            rlog.start_frame(index=frame.index, log_time_ns=frame.log_time_ns)
            rlog.log_depth_frame(frame)
            rlog.log_cloud(rng.normal(size=(500, 3)).astype(np.float32))
            rlog.log_prediction(_objects(rng))
        assert not out.exists()  # written under a temporary name until close
    assert out.is_file() and rlog.frames == 3
    rrd = read_rrd(out)
    assert rrd["/world/objects/points"]["frames"] == [10, 11, 12]  # DepthFrame.index
    assert rrd["/world/cloud"]["frames"] == [10, 11, 12]
    # SDK clocks start near zero: a duration timeline, not a 1970 timestamp
    assert rrd["/world/cloud"]["time_type"] == "duration[ns]"
    assert rrd["/world/cloud"]["time_ns"] == [0, 33_000_000, 66_000_000]
    (context,) = rrd["/world"]["AnnotationContext:context"][0]
    infos = [c["class_description"]["info"] for c in context]
    assert [i["label"] for i in infos] == list(LABELS)
    r, g, b = color_of("take a seat", 1)  # OpenAD's synonym of sittable gets sittable's colour
    assert infos[1]["color"] == (r << 24 | g << 16 | b << 8 | 255)
    # boxes: dominant label other than none, with its share of the object's points
    labels = rrd["/world/objects/boxes"]["Boxes3D:labels"][0]
    assert labels == ["#3 grasp 100%", "#7 take a seat 33%"]
    assert rrd["/world/objects/boxes"]["Boxes3D:class_ids"][0] == [0, 1]
    # the colour camera is static, posed by the inverse of T_color_depth
    assert rrd["/world/camera/color"]["static"]
    assert rrd["/world/camera/color"]["Transform3D:translation"][0][0] == pytest.approx(
        [0.015, 0, 0]
    )
    assert rrd["/world/camera/color/image"]["frames"] == [10, 11, 12]
    # one score colouring per label; high scores are bright (viridis yellow), low dark
    grasp = np.asarray(rrd["/world/scores/grasp"]["Points3D:colors"][0], np.uint32)
    assert len(rrd["/world/scores/take_a_seat"]["Points3D:colors"][0]) == 300
    red = grasp >> 24
    assert red[:150].mean() > red[150:].mean() + 50
    assert rrd["/stats/objects"]["Scalars:scalars"][0] == [2.0]
    assert rrd["/timings/model"]["Scalars:scalars"][0] == [30.0]


def test_logger_without_colour_calibration_and_boxes_given(tmp_path: Path) -> None:
    out = tmp_path / "plain.rrd"
    frame = depth_frame(
        0, np.ones((24, 32), np.float32), INTR, topic="/d", color=np.zeros((24, 32, 3), np.uint8)
    )
    pts = np.zeros((4, 3), np.float32)
    scores = np.tile(np.float32([0.1, 0.1, 0.8]), (4, 1))
    box = ObjectPrediction(
        id=1,
        centroid=np.zeros(3, np.float32),
        box_min=np.float32([-1, -1, -1]),
        box_max=np.float32([1, 2, 3]),
        point_count=4,
        sample_count=4,
        label_fraction=np.float32([0, 0, 1]),
        label_max_score=np.float32([0.1, 0.1, 0.8]),
        dominant_label="none",
        dominant_fraction=1.0,
    )
    with RerunLogger(LABELS, out, recording_name="plain") as rlog:
        rlog.start_frame(index=0, log_time_ns=0)
        rlog.log_depth_frame(frame)
        pred = _prediction(pts, np.ones(4, int), scores)
        rlog.log_prediction(dataclasses.replace(pred, objects=(box,)))
    rrd = read_rrd(out)
    assert rrd["/images/color"]["frames"] == [0]
    assert "/world/camera/color" not in rrd
    assert rrd["/world/objects/boxes"]["Boxes3D:labels"][0] == ["#1 none 100%"]
    assert rrd["/world/objects/boxes"]["Boxes3D:half_sizes"][0] == [[1.0, 1.5, 2.0]]
    assert "/timings/model" not in rrd  # no timings given, no time series


@pytest.mark.parametrize(
    ("scores", "affordance_ids", "match"),
    [
        (np.zeros((5, 2), np.float32), np.zeros(5, int), "scores have shape"),
        (np.zeros((5, 3), np.float32), np.array([0, 3, 0, 0, 0]), "outside"),
        (np.zeros((5, 3), np.float32), np.zeros(4, int), "affordance_ids have shape"),
    ],
)
def test_bad_predictions_leave_no_output(
    tmp_path: Path, scores: np.ndarray, affordance_ids: np.ndarray, match: str
) -> None:
    out = tmp_path / "bad.rrd"
    pred = _prediction(np.zeros((5, 3), np.float32), np.ones(5, int), np.zeros((5, 3)))
    pred = dataclasses.replace(pred, scores=scores, affordance_ids=affordance_ids)
    with pytest.raises(AffordLogsError, match=match):
        with RerunLogger(LABELS, out) as rlog:
            rlog.start_frame(index=0, log_time_ns=0)
            rlog.log_prediction(pred)
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_logger_output_rules(tmp_path: Path) -> None:
    out = tmp_path / "old.rrd"
    out.write_bytes(b"old")
    with pytest.raises(OutputError, match="exists"):
        RerunLogger(LABELS, out)
    with RerunLogger(LABELS, out, force=True) as rlog:
        rlog.start_frame(index=0, log_time_ns=0)
        rlog.log_cloud(np.zeros((1, 3), np.float32))
    assert out.read_bytes() != b"old"
    with pytest.raises(OutputError, match=".rrd"):
        RerunLogger(LABELS, tmp_path / "x.mcap")


def test_object_boxes_and_score_colors() -> None:
    from afford_logs.viz.log import object_boxes, score_colors

    lo, hi = object_boxes(
        points_cam=np.array([[0, 0, 0], [1, 2, 3], [5, 5, 5]], np.float32),
        object_ids=np.array([2, 2, 5]),
        ids=np.array([2, 5]),
    )
    assert lo.tolist() == [[0, 0, 0], [5, 5, 5]] and hi.tolist() == [[1, 2, 3], [5, 5, 5]]
    c = score_colors(np.array([0.0, 1.0, np.nan, 7.0]))
    assert c[0].tolist() == [68, 1, 84] and c[1].tolist() == [253, 231, 37]
    assert c[2].tolist() == c[0].tolist() and c[3].tolist() == c[1].tolist()


def test_importing_viz_does_not_import_rerun() -> None:
    import subprocess
    import sys

    code = "import sys, afford_logs.viz; print('rerun' in sys.modules)"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.stdout.strip() == "False", res.stderr


def test_logger_draws_each_objects_frame_axes(tmp_path: Path) -> None:
    """An object with its object frame gets three arrows from its centroid (x, y, z of R)."""
    from afford_logs.geometry.frame import object_rotation

    out = tmp_path / "axes.rrd"
    R = object_rotation(up=np.array([0.0, -0.8, -0.6]))
    pts = np.array([[0.0, 0.0, 1.0], [0.2, 0.0, 1.0], [0.0, 0.1, 1.2]], np.float32)
    scores = np.tile(np.float32([0.1, 0.1, 0.8]), (3, 1))
    pred = _prediction(pts, np.ones(3, int), scores)
    framed = dataclasses.replace(pred.objects[0], R_cam_object=R, up_source="support_plane")
    with RerunLogger(LABELS, out, recording_name="axes") as rlog:
        rlog.start_frame(index=0, log_time_ns=0)
        rlog.log_prediction(dataclasses.replace(pred, objects=(framed,)))
        rlog.start_frame(index=1, log_time_ns=1)
        rlog.log_prediction(pred)  # not framed (an old output): the axes are cleared
    axes = read_rrd(out)["/world/objects/axes"]
    assert axes["frames"] == [0, 1]
    vectors = np.array(axes["Arrows3D:vectors"][0])  # (3, 3): one row per axis
    origins = np.array(axes["Arrows3D:origins"][0])
    np.testing.assert_allclose(origins, np.repeat(pts.mean(axis=0)[None], 3, axis=0), atol=1e-6)
    length = 0.5 * 0.2  # half the largest box side (x: 0.2 m), at least 5 cm
    np.testing.assert_allclose(vectors, (R * length).T, atol=1e-6)
    assert axes["Arrows3D:vectors"][1] == []
