"""infer end to end on real files: synthetic recordings with ground truth, the real RealSense bag.

The model is a small untrained checkpoint made with the model package's own API (the shipped
default is not needed to test the pipeline); labels go through the bundled MiniLM encoder.
"""

from __future__ import annotations

import dataclasses
import json
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner
from frame_predictions import make_prediction

from afford_logs.errors import (
    AffordLogsError,
    CheckpointError,
    ConfigError,
    LabelError,
    OutputError,
    RecordingError,
)
from afford_logs.infer import infer_recording
from afford_logs.io import afford_msgs
from afford_logs.types import FramePrediction

REPO = Path(__file__).resolve().parents[1]
SCHEMAS = REPO / "schemas" / "afford_logs" / "msg"
LABELS = "grasp, contain, cut"


@pytest.fixture(scope="module")
def scene_bag(synth_bag: Callable[..., Path]) -> Path:
    """A 3-object, 2-frame, 640x480 synthetic recording (realsense-ros ROS 1 bag)."""
    return synth_bag("scene", frames=2, objects=3, seed=1)


@pytest.fixture(scope="module")
def scene_out(scene_bag: Path, tiny_model: Path) -> tuple[Path, Any, list[FramePrediction]]:
    results: list[FramePrediction] = []
    out = scene_bag.with_name("scene-afford.mcap")
    summary = infer_recording(
        src=scene_bag, dst=out, labels=LABELS, model=tiny_model, progress=False,
        on_frame=results.append,
    )  # fmt: skip
    return out, summary, results


# ---------------------------------------------------------------- schemas


def test_embedded_definitions_equal_the_schema_files() -> None:
    files = {f"afford_logs/msg/{p.stem}": p.read_text() for p in SCHEMAS.glob("*.msg")}
    assert files == afford_msgs.MSG_TEXTS
    # the registered schema starts with the frame definition, then each dependency
    text = afford_msgs.frame_msgdef()
    assert text.startswith(files["afford_logs/msg/AffordanceFrame"].rstrip("\n"))
    for dep in ("AffordanceObject", "StageTiming"):
        assert f"MSG: afford_logs/{dep}\n{files['afford_logs/msg/' + dep].rstrip()}" in text


def test_schema_files_parse_with_rosbags() -> None:
    from rosbags.typesys import get_types_from_msg

    for path in SCHEMAS.glob("*.msg"):
        types = get_types_from_msg(path.read_text(), f"afford_logs/msg/{path.stem}")
        assert f"afford_logs/msg/{path.stem}" in types
    fields = dict(
        (name, kind)
        for name, kind in get_types_from_msg(
            (SCHEMAS / "AffordanceObject.msg").read_text(), "afford_logs/msg/AffordanceObject"
        )["afford_logs/msg/AffordanceObject"][1]
    )
    assert {"id", "centroid", "box_min", "box_max", "point_count", "label_fraction"} <= set(fields)


def test_label_field_names_are_unique_and_safe() -> None:
    names = afford_msgs.label_field_names(["wrap grasp", "score", "x", "wrap-grasp", "none"])
    assert names == ["wrap_grasp", "score_score", "x_score", "wrap_grasp_score", "none"]


def _prediction(labels: tuple[str, ...], *, seed: int = 0) -> FramePrediction:
    """A FramePrediction made by hand: two objects, every field set."""
    rng = np.random.default_rng(seed)
    return make_prediction(
        points=rng.normal(size=(50, 3)).astype(np.float32),
        object_ids=np.repeat([4, 9], [30, 20]),
        scores=rng.dirichlet(np.ones(len(labels)), 50).astype(np.float32),
        labels=labels,
        frame_index=17,
        stamp_ns=1_700_000_000_123_456_789,
        log_time_ns=1_700_000_000_200_000_000,
        pixel_index=rng.permutation(640 * 480)[:50],
        timings_ms={"deproject": 1.5, "localize": 20.25, "sample": 3.0, "model": 40.0},
    )


def test_frame_prediction_round_trip_through_mcap(tmp_path: Path) -> None:
    """encode -> MCAP bytes on disk -> read and decode gives the same FramePrediction."""
    from afford_logs.io.mcap_in import read_messages
    from afford_logs.io.mcap_out import POINTCLOUD2_MSGDEF, McapRos2Writer

    labels = ("grasp", "wrap grasp", "x", "none")  # a blank and a clash with a point field
    want = _prediction(labels)
    path = tmp_path / "pred.mcap"
    with path.open("wb") as f, McapRos2Writer(f) as w:
        w.add_schema_text(afford_msgs.FRAME_MSGTYPE, afford_msgs.frame_msgdef())
        w.add_schema_text(afford_msgs.POINTS_MSGTYPE, POINTCLOUD2_MSGDEF)
        for topic, msgtype, cdr in (
            ("/afford/points", afford_msgs.POINTS_MSGTYPE, afford_msgs.encode_points(want)),
            ("/afford/frame", afford_msgs.FRAME_MSGTYPE, afford_msgs.encode_frame(want)),
        ):
            w.write(topic=topic, msgtype=msgtype, cdr=cdr, log_time_ns=want.log_time_ns)
    msgs = {
        m.topic: m
        for m in read_messages(path, decode={afford_msgs.FRAME_MSGTYPE, afford_msgs.POINTS_MSGTYPE})
    }
    assert msgs["/afford/frame"].msg.label_fields == ["grasp", "wrap_grasp", "x_score", "none"]
    got = afford_msgs.decode_prediction(
        msgs["/afford/points"].msg,
        msgs["/afford/frame"].msg,
        log_time_ns=msgs["/afford/frame"].log_time_ns,
    )
    for name in ("frame_index", "stamp_ns", "log_time_ns", "frame_id", "labels", "timings_ms"):
        assert getattr(got, name) == getattr(want, name), name
    for name in ("points", "object_ids", "affordance_ids", "scores", "pixel_index"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    assert len(got.objects) == 2
    for g, w_obj in zip(got.objects, want.objects, strict=True):
        for name in ("id", "point_count", "sample_count", "dominant_label"):
            assert getattr(g, name) == getattr(w_obj, name), name
        assert g.dominant_fraction == pytest.approx(w_obj.dominant_fraction)
        for name in ("centroid", "box_min", "box_max", "label_fraction", "label_max_score"):
            np.testing.assert_array_equal(getattr(g, name), getattr(w_obj, name), err_msg=name)
    # a cloud without its frame message: the points, read with the labels given
    alone = afford_msgs.decode_prediction(
        msgs["/afford/points"].msg, None, labels=labels, label_fields=()
    )
    assert alone.objects == () and alone.stamp_ns == want.stamp_ns
    np.testing.assert_array_equal(alone.scores, want.scores)


def test_object_frame_round_trips_and_old_frames_decode_without_it() -> None:
    """orientation / up_source per object and up / up_source per frame survive CDR; a frame of
    an older schema (without them) decodes with the frame unknown."""
    from afford_logs.geometry.frame import object_rotation
    from afford_logs.types import UpSource

    labels = ("grasp", "none")
    plain = _prediction(labels)
    up = np.array([0.1, -0.9, -0.42])
    up /= np.linalg.norm(up)
    R = object_rotation(up=up)
    objects = tuple(
        dataclasses.replace(o, R_cam_object=R, up_source=UpSource.ACCELEROMETER)
        for o in plain.objects
    )
    want = dataclasses.replace(plain, objects=objects, up=up, up_source=UpSource.ACCELEROMETER)
    store = afford_msgs.afford_typestore()
    frame = store.deserialize_cdr(afford_msgs.encode_frame(want), afford_msgs.FRAME_MSGTYPE)
    points = store.deserialize_cdr(afford_msgs.encode_points(want), afford_msgs.POINTS_MSGTYPE)
    assert frame.up_source == "accelerometer" and frame.objects[0].up_source == "accelerometer"
    got = afford_msgs.decode_prediction(points, frame)
    assert got.up_source is UpSource.ACCELEROMETER
    np.testing.assert_allclose(got.up, up)
    for o in got.objects:
        assert o.up_source is UpSource.ACCELEROMETER
        np.testing.assert_allclose(o.R_cam_object, R, atol=1e-6)
    # an object written without a frame: identity orientation, empty source, decoded as unknown
    unknown = afford_msgs.decode_prediction(
        points,
        store.deserialize_cdr(afford_msgs.encode_frame(plain), afford_msgs.FRAME_MSGTYPE),
    )
    assert unknown.up is None and unknown.up_source is None
    assert all(o.R_cam_object is None and o.up_source is None for o in unknown.objects)

    class OldObject:  # a decoded AffordanceObject of the schema before the object frame
        def __init__(self, new: object) -> None:
            for name in afford_msgs._object_fields(new, point=lambda p: p):
                setattr(self, name, getattr(new, name))

    class OldFrame:
        def __init__(self, new: object) -> None:
            for name in ("header", "frame_index", "labels", "label_fields", "timings"):
                setattr(self, name, getattr(new, name))
            self.objects = [OldObject(o) for o in new.objects]  # type: ignore[attr-defined]

    old = afford_msgs.decode_prediction(points, OldFrame(frame))
    assert old.up is None and len(old.objects) == 2
    assert all(o.R_cam_object is None for o in old.objects)


def test_object_summary_and_dominant_label() -> None:
    from afford_logs.summary import dominant_labels, summarize_object

    labels = ("grasp", "take a seat", "none")
    ids, dom, share = dominant_labels(
        labels, object_ids=np.array([5, 5, 5, 2, 2]), label_ids=np.array([2, 2, 1, 2, 2])
    )
    assert ids.tolist() == [2, 5]
    assert dom.tolist() == [2, 1]  # object 2: only none; object 5: take a seat beats none
    assert share.tolist() == pytest.approx([1.0, 1 / 3])
    pts = np.array([[0, 0, 1], [1, 2, 3], [2, 1, 2]], np.float32)
    scores = np.array([[0.2, 0.1, 0.7], [0.1, 0.6, 0.3], [0.1, 0.2, 0.7]], np.float32)
    o = summarize_object(
        object_id=5, points=pts, scores=scores, label_ids=scores.argmax(axis=1), labels=labels,
        sample_count=3,
    )  # fmt: skip
    assert (o.id, o.point_count, o.sample_count) == (5, 3, 3)
    assert o.dominant_label == "take a seat" and o.dominant_fraction == pytest.approx(1 / 3)
    np.testing.assert_allclose(o.label_fraction, [0, 1 / 3, 2 / 3])
    np.testing.assert_allclose(o.label_max_score, [0.2, 0.6, 0.7])
    assert o.box_min.tolist() == [0, 0, 1] and o.box_max.tolist() == [2, 2, 3]
    np.testing.assert_allclose(o.centroid, [1, 1, 2])


# ---------------------------------------------------------------- output content


def _raw_by_topic(path: Path) -> dict[str, list[bytes]]:
    from mcap.reader import make_reader

    out: dict[str, list[bytes]] = defaultdict(list)
    with path.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=True):
            out[channel.topic].append(bytes(message.data))
    return out


def test_output_holds_every_input_message_unchanged(scene_bag: Path, scene_out: Any) -> None:
    from afford_logs.io.bags import open_recording

    out, summary, _ = scene_out
    expected: dict[str, list[bytes]] = defaultdict(list)
    with open_recording(scene_bag) as rec:
        for msg in rec.messages():
            expected[msg.topic].append(msg.cdr)
    got = _raw_by_topic(out)
    assert set(got) == set(expected) | {"/afford/points", "/afford/frame"}
    for topic, payloads in expected.items():
        assert len(got[topic]) == len(payloads), topic
        assert got[topic] == payloads, topic
    assert len(got["/afford/frame"]) == len(got["/afford/points"]) == summary.frames == 2
    assert summary.messages_in == sum(len(v) for v in expected.values())


def test_afford_channels_decode_with_mcap_ros2(scene_bag: Path, scene_out: Any) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from afford_logs.io.bags import open_recording
    from afford_logs.io.pointcloud2 import cloud_array_from_msg

    out, _, results = scene_out
    with open_recording(scene_bag) as rec:
        depth = [(f.stamp_ns, f.log_time_ns, f.frame_id) for f in rec.depth_frames()]
    frames, clouds = [], []
    with out.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, msg in reader.iter_decoded_messages(
            topics=["/afford/frame", "/afford/points"]
        ):
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            (frames if channel.topic == "/afford/frame" else clouds).append(
                (stamp, message.log_time, msg.header.frame_id, msg)
            )
            if channel.topic == "/afford/frame":
                assert schema.name == "afford_logs/msg/AffordanceFrame"
                assert schema.data.decode() == afford_msgs.frame_msgdef()
    assert [f[:3] for f in frames] == depth
    assert [c[:3] for c in clouds] == depth
    for (_, _, _, fmsg), (_, _, _, cmsg), result in zip(frames, clouds, results, strict=True):
        assert list(fmsg.labels) == ["grasp", "contain", "cut", "none"]
        assert [t.name for t in fmsg.timings] == ["deproject", "localize", "sample", "model"]
        cloud = cloud_array_from_msg(cmsg)
        assert cloud.dtype.names == (
            "x", "y", "z", "object_id", "affordance_id", "score",
            "grasp", "contain", "cut", "none", "pixel_index",
        )  # fmt: skip
        ids = sorted(int(o.id) for o in fmsg.objects)
        assert sorted(np.unique(cloud["object_id"]).tolist()) == ids
        assert sum(int(o.point_count) for o in fmsg.objects) == len(cloud)
        scores = np.stack([cloud[n] for n in ("grasp", "contain", "cut", "none")], axis=1)
        assert np.allclose(scores.sum(axis=1), 1.0, atol=1e-4)
        assert (cloud["affordance_id"] == scores.argmax(axis=1)).all()
        assert np.allclose(cloud["score"], scores.max(axis=1))
        for o in fmsg.objects:
            assert np.isclose(sum(o.label_fraction), 1.0, atol=1e-5)
            pts = cloud[cloud["object_id"] == o.id]
            assert np.isclose(o.box_min.z, pts["z"].min()) and np.isclose(
                o.box_max.z, pts["z"].max()
            )
        assert len(cloud) == len(result.points)


def test_synthetic_recording_localization_acceptance(scene_out: Any) -> None:
    """Acceptance: object precision and recall >= 0.9 on a 3-object synthetic recording."""
    from afford_logs.evaluate_recording import evaluate_recording

    out, summary, _ = scene_out
    res = evaluate_recording(src=out)
    assert res["frames"] == 2
    assert res["tp"] + res["fn"] == 6  # 3 objects in view in both frames
    assert res["precision"] >= 0.9, res
    assert res["recall"] >= 0.9, res
    assert 0.0 <= res["mIoU"] <= 1.0 and 0.0 <= res["Acc"] <= 1.0 and res["points"] > 1000
    assert res["label_classes"] == {"grasp": "grasp", "contain": "contain", "cut": "cut",
                                    "none": "none"}  # fmt: skip
    # object ids stay the same over the two frames (the camera moves little in 1/30 s)
    assert summary.objects_per_frame == [3, 3]
    assert sorted(summary.dominant) == [1, 2, 3]


def test_tracker_ids_and_stage_timings_in_summary(scene_out: Any) -> None:
    _, summary, results = scene_out
    assert [sorted(o.id for o in r.objects) for r in results] == [[1, 2, 3], [1, 2, 3]]
    assert set(summary.median_ms) == {"deproject", "localize", "sample", "model", "write"}
    assert all(v > 0 for v in summary.median_ms.values())
    json.dumps(summary.as_dict())


# ---------------------------------------------------------------- real recording


def test_real_recording_finds_the_backpack_in_both_frames(
    real_bag: Path, tiny_model: Path, tmp_path: Path
) -> None:
    results: list[FramePrediction] = []
    summary = infer_recording(
        src=real_bag,
        dst=tmp_path / "real.mcap",
        labels="grasp, contain",
        model=tiny_model,
        rrd=tmp_path / "real.rrd",
        progress=False,
        on_frame=results.append,
    )
    assert summary.frames == 2
    assert (tmp_path / "real.rrd").stat().st_size > 0
    for r in results:
        plausible = []
        for o in r.objects:
            pts = r.points[r.object_ids == o.id]
            extent = float((o.box_max - o.box_min).max())
            if 0.5 <= float(np.median(pts[:, 2])) <= 1.5 and 0.3 <= extent <= 1.2:
                plausible.append(o.point_count)
        # the backpack on the chair: tens of thousands of points at about 1.4 m
        assert plausible and max(plausible) > 5000, [
            (o.point_count, float(o.centroid[2])) for o in r.objects
        ]


# ---------------------------------------------------------------- bad input


def _one_line(err: pytest.ExceptionInfo[AffordLogsError]) -> str:
    msg = str(err.value)
    assert "\n" not in msg and msg
    return msg


def test_checkpoint_that_is_not_one(scene_bag: Path, tmp_path: Path) -> None:
    bad = tmp_path / "model.pt"
    bad.write_text("not a checkpoint")
    out = tmp_path / "out.mcap"
    with pytest.raises(CheckpointError) as err:
        infer_recording(src=scene_bag, dst=out, labels=LABELS, model=bad, progress=False)
    assert "model.pt" in _one_line(err)
    assert not out.exists() and list(tmp_path.iterdir()) == [bad]


@pytest.mark.parametrize("labels", ["", " , ,", ",;", "none"])
def test_empty_labels(scene_bag: Path, tmp_path: Path, labels: str) -> None:
    with pytest.raises(LabelError) as err:
        infer_recording(src=scene_bag, dst=tmp_path / "o.mcap", labels=labels, progress=False)
    assert "--labels" in _one_line(err)


def test_recording_without_depth_stream(tmp_path: Path, tiny_model: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    bag = tmp_path / "chatter"
    with Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        for i in range(3):
            msg = store.types["std_msgs/msg/String"](data=f"hello {i}")
            w.write(conn, i * 1000, store.serialize_cdr(msg, "std_msgs/msg/String"))
    with pytest.raises(RecordingError) as err:
        infer_recording(
            src=bag, dst=tmp_path / "o.mcap", labels=LABELS, model=tiny_model, progress=False
        )
    _one_line(err)
    assert not (tmp_path / "o.mcap").exists()


def test_frames_without_valid_depth_get_zero_objects(tmp_path: Path, tiny_model: Path) -> None:
    from afford_logs.data.scenes import SceneConfig, render_frames
    from afford_logs.io.writers import write_recording

    frames = list(render_frames(SceneConfig(frames=3, objects=2, seed=4, width=320, height=240)))
    blank = np.zeros_like(frames[1].depth_m)
    frames[1] = dataclasses.replace(frames[1], depth_m=blank)
    bag = tmp_path / "holes.bag"
    write_recording(bag, layout="realsense-ros1", frames=frames, progress=False)
    summary = infer_recording(
        src=bag, dst=tmp_path / "o.mcap", labels=LABELS, model=tiny_model, progress=False
    )
    assert summary.frames == 3
    counts = summary.objects_per_frame
    assert counts[1] == 0 and counts[0] > 0 and counts[2] > 0
    got = _raw_by_topic(tmp_path / "o.mcap")
    assert len(got["/afford/frame"]) == 3
    store = afford_msgs.afford_typestore()
    frame1 = store.deserialize_cdr(got["/afford/frame"][1], afford_msgs.FRAME_MSGTYPE)
    assert list(frame1.objects) == [] and frame1.frame_index == 1


def test_output_rules(scene_bag: Path, tiny_model: Path, tmp_path: Path) -> None:
    existing = tmp_path / "exists.mcap"
    existing.write_bytes(b"keep me")
    with pytest.raises(OutputError) as err:
        infer_recording(
            src=scene_bag, dst=existing, labels=LABELS, model=tiny_model, progress=False
        )
    assert "--force" in _one_line(err)
    assert existing.read_bytes() == b"keep me"
    with pytest.raises(OutputError):
        infer_recording(src=scene_bag, dst=tmp_path / "out.bag", labels=LABELS, progress=False)


def test_output_compression_changes_the_chunks_not_the_messages(
    scene_bag: Path, tiny_model: Path, tmp_path: Path
) -> None:
    """--compression zstd / none: the chunks say so, every message is the same as lz4's (but
    the stage timings in /afford/frame)."""
    from mcap.reader import make_reader

    from afford_logs.cli.main import main

    messages, chunk_kinds = {}, {}
    for compression in ("lz4", "zstd", "none"):
        out = tmp_path / f"{compression}.mcap"
        args = ["infer", str(scene_bag), "-o", str(out), "--labels", LABELS, "--model",
                str(tiny_model), "--max-frames", "2", "--compression", compression, "--quiet"]  # fmt: skip
        res = CliRunner().invoke(main, args)
        assert res.exit_code == 0, res.output
        with out.open("rb") as f:
            reader = make_reader(f)
            chunk_kinds[compression] = {c.compression for c in reader.get_summary().chunk_indexes}
            messages[compression] = [  # /afford/frame holds this run's stage timings
                (ch.topic, m.log_time, b"" if ch.topic == afford_msgs.FRAME_TOPIC else m.data)
                for _, ch, m in reader.iter_messages()
            ]
    assert chunk_kinds == {"lz4": {"lz4"}, "zstd": {"zstd"}, "none": {""}}
    assert messages["zstd"] == messages["lz4"] == messages["none"]
    assert sum(t == afford_msgs.POINTS_TOPIC for t, _, _ in messages["lz4"]) == 2
    res = CliRunner().invoke(main, [*args[:-3], "--compression", "gzip"])
    assert res.exit_code == 2 and "gzip" in res.output
    with pytest.raises(ConfigError, match="gzip"):
        infer_recording(src=scene_bag, dst=tmp_path / "x.mcap", compression="gzip")
    assert not (tmp_path / "x.mcap").exists()


# ---------------------------------------------------------------- CLI


def test_cli_infer_then_eval_recording(scene_bag: Path, tiny_model: Path, tmp_path: Path) -> None:
    from afford_logs.cli.main import main

    out = tmp_path / "cli.mcap"
    runner = CliRunner()
    res = runner.invoke(
        main,
        ["infer", str(scene_bag), "-o", str(out), "--labels", "grasp, pour", "--model",
         str(tiny_model), "--stride", "2", "--max-frames", "1", "--quiet"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "frames            1" in res.output and "median ms" in res.output
    assert "localize" in res.output and "dominant label" in res.output
    res = runner.invoke(main, ["eval-recording", str(out), "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert set(data) == {"precision", "recall", "mIoU", "Acc", "mAcc", "frames"}
    assert data["frames"] == 1
    # bad input: one line on stderr, exit 1
    res = runner.invoke(main, ["infer", str(scene_bag), "-o", str(out), "--labels", " , "])
    assert res.exit_code == 1 and res.output.startswith("error: ") and res.output.count("\n") == 1
    res = runner.invoke(main, ["eval-recording", str(scene_bag)])
    assert res.exit_code == 1 and "error:" in res.output


def test_cli_infer_without_labels_queries_the_19_classes(
    scene_bag: Path, tiny_model: Path, tmp_path: Path
) -> None:
    """Acceptance (issue 11): infer without --labels writes 19 label fields (the 18 OpenAD
    affordances + none) and eval-recording scores over those 19 classes."""
    from afford_logs.cli.main import main
    from afford_logs.io.pointcloud2 import cloud_array_from_msg
    from afford_logs.labels import AFFORDANCES

    out = tmp_path / "all.mcap"
    runner = CliRunner()
    res = runner.invoke(
        main, ["infer", str(scene_bag), "-o", str(out), "--model", str(tiny_model),
               "--max-frames", "1", "--quiet"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "the 18 OpenAD affordances + none" in res.output
    store = afford_msgs.afford_typestore()
    raw = _raw_by_topic(out)
    frame = store.deserialize_cdr(raw["/afford/frame"][0], afford_msgs.FRAME_MSGTYPE)
    assert tuple(frame.labels) == AFFORDANCES and len(frame.label_fields) == 19
    cloud = cloud_array_from_msg(
        store.deserialize_cdr(raw["/afford/points"][0], "sensor_msgs/msg/PointCloud2")
    )
    assert cloud.dtype.names == (*afford_msgs.POINT_FIELDS, *AFFORDANCES, afford_msgs.PIXEL_FIELD)
    res = runner.invoke(main, ["eval-recording", str(out)])
    assert res.exit_code == 0, res.output
    assert "the 19 OpenAD classes" in res.output and "queried" not in res.output
    res = runner.invoke(main, ["eval-recording", str(tmp_path / "cli.mcap")])  # not there
    assert res.exit_code == 1


def test_infer_reads_a_convert_output(scene_bag: Path, scene_out: Any, tiny_model: Path) -> None:
    from afford_logs.convert import convert_recording

    mcap = scene_bag.with_name("scene-converted.mcap")
    convert_recording(src=scene_bag, dst=mcap, progress=False, force=True)
    out = scene_bag.with_name("scene-converted-afford.mcap")
    summary = infer_recording(
        src=mcap, dst=out, labels=LABELS, model=tiny_model, progress=False, force=True
    )
    assert summary.objects_per_frame == scene_out[1].objects_per_frame
    got = _raw_by_topic(out)
    assert got.keys() >= _raw_by_topic(mcap).keys()
    assert all(got[t] == v for t, v in _raw_by_topic(mcap).items())


# ---------------------------------------------------------------- one crop path


def test_infer_predict_and_export_see_the_same_object(
    scene_bag: Path, scene_out: Any, tiny_model: Path, tmp_path: Path
) -> None:
    """The three jobs crop an object alike: infer's per-point labels are predict's on the
    object's points given the frame's up, and export's sample is what the model saw in infer."""
    from afford_logs.data.datasets import read_records
    from afford_logs.export import export_recording
    from afford_logs.model.predictor import load_predictor
    from afford_logs.predict import predict_cloud_file

    _, _, results = scene_out
    first = results[0]
    labels = list(first.labels)
    export_recording(src=scene_bag, out_dir=tmp_path / "ds", max_frames=1, progress=False)
    records = {
        r["shape_id"]: r for r in read_records(tmp_path / "ds" / "partial_view_train_data.pkl")
    }
    index = json.loads((tmp_path / "ds" / "export_index.json").read_text())["views"]
    predictor = load_predictor(tiny_model)
    assert len(first.objects) == 3
    assert first.up_source == "support_plane" and first.up is not None
    for obj in first.objects:
        mine = first.object_ids == obj.id
        points = first.points[mine]
        np.save(tmp_path / "obj.npy", points)
        predict_cloud_file(
            src=tmp_path / "obj.npy", out=tmp_path / "obj.npz", labels=labels, model=tiny_model,
            force=True, up=first.up,
        )  # fmt: skip
        with np.load(tmp_path / "obj.npz") as got:
            assert (got["label_ids"] == first.affordance_ids[mine]).all()
            np.testing.assert_allclose(got["scores"], first.scores[mine], atol=1e-5)
        # export: the same sample; the model on it answers as infer did at those pixels
        view = next(v for v in index if v["object_id"] == obj.id)
        coord = records[view["shape_id"]]["partial"][view["view"]]["coordinate"]
        probs = predictor.predict(coord[None], labels, fps_sorted=True)[0]
        at_pixel = np.full(int(first.pixel_index.max()) + 1, -1)
        at_pixel[first.pixel_index[mine]] = first.affordance_ids[mine]
        assert (probs.argmax(axis=1) == at_pixel[view["pixel_index"]]).all()
        assert view["point_count"] == obj.point_count
