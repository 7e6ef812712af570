"""Encoding of the channels afford-logs infer adds: ``/afford/frame`` and ``/afford/points``.

The message definitions are the ``.msg`` files under ``schemas/afford_logs/msg/`` at the top of
the repository (the published, canonical copies, next to ``schemas/README.md``). They are also
embedded here, byte for byte, because an installed wheel carries no ``schemas/`` folder and a
build-time copy would be a second source of truth; ``tests/test_infer.py`` checks that the
embedded texts equal the files. Encoding uses a rosbags ROS 2 typestore with these types
registered; the ros2msg schema written into MCAP is the frame definition followed by its
dependencies, in the format Foxglove, Rerun and mcap_ros2 read.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.io.ros import ros2_msgdef, ros2_store
from afford_logs.io.ros_msgs import header_stamp_ns, split_ns

FRAME_TOPIC = "/afford/frame"
POINTS_TOPIC = "/afford/points"
FRAME_MSGTYPE = "afford_logs/msg/AffordanceFrame"
OBJECT_MSGTYPE = "afford_logs/msg/AffordanceObject"
TIMING_MSGTYPE = "afford_logs/msg/StageTiming"
POINTS_MSGTYPE = "sensor_msgs/msg/PointCloud2"

#: fixed point fields of /afford/points, before the per-label score fields
POINT_FIELDS: tuple[str, ...] = ("x", "y", "z", "object_id", "affordance_id", "score")
#: last point field: flat index of the point's pixel in the depth image (row * width + col)
PIXEL_FIELD = "pixel_index"

MSG_TEXTS: dict[str, str] = {
    "afford_logs/msg/AffordanceFrame": """\
# Objects and affordance predictions of one depth frame, published by afford-logs infer on
# /afford/frame. The points of every object are on /afford/points with the same header.

# stamp and frame_id of the depth image the objects were found in (camera optical frame)
std_msgs/Header header

# index of the depth frame in the input recording (0-based, counted before --stride)
uint32 frame_index

# query labels in model order; affordance_id in /afford/points and the per-label arrays of
# each object index into this list; the last label is always "none" (background)
string[] labels

# point field name in /afford/points of each label's score (label with spaces as '_')
string[] label_fields

# the objects found in this frame, largest first
AffordanceObject[] objects

# milliseconds spent on this frame, one entry per pipeline stage
StageTiming[] timings
""",
    "afford_logs/msg/AffordanceObject": """\
# One localized object of one frame, with its affordance summary (afford-logs).

# tracking id, stable across frames while the object stays in view; object_id in /afford/points
uint16 id

# centroid and axis-aligned bounding box of the object's points, metres, header.frame_id
geometry_msgs/Point centroid
geometry_msgs/Point box_min
geometry_msgs/Point box_max

# number of object points (all written to /afford/points) and of points the model saw
uint32 point_count
uint32 sample_count

# per query label (same order as AffordanceFrame.labels): share of the object's points whose
# most likely label it is, and the highest probability of that label on any point
float32[] label_fraction
float32[] label_max_score

# the label with the largest share among the labels other than "none" ("none" when no point
# prefers another label), and that share
string dominant_label
float32 dominant_fraction
""",
    "afford_logs/msg/StageTiming": """\
# Wall-clock time of one pipeline stage for one frame (afford-logs).

# stage name: deproject, localize, sample (FPS, normalisation, mapping back), model;
# writing the frame's own messages comes after and is in the run summary only
string name
float32 ms
""",
}
"""The embedded copies of ``schemas/afford_logs/msg/*.msg`` (must stay equal to the files)."""

_SEPARATOR = "=" * 80


@dataclass(frozen=True, eq=False)
class ObjectSummary:
    """What ``/afford/frame`` says about one object (arrays are per query label)."""

    id: int
    centroid: NDArray[np.float32]  # (3,)
    box_min: NDArray[np.float32]  # (3,)
    box_max: NDArray[np.float32]  # (3,)
    point_count: int
    sample_count: int
    label_fraction: NDArray[np.float32]  # (L,)
    label_max_score: NDArray[np.float32]  # (L,)
    dominant_label: str
    dominant_fraction: float


@dataclass(frozen=True, eq=False)
class FrameSummary:
    """The content of one ``afford_logs/msg/AffordanceFrame``."""

    stamp_ns: int
    frame_id: str
    frame_index: int
    labels: tuple[str, ...]
    label_fields: tuple[str, ...]
    objects: tuple[ObjectSummary, ...]
    timings_ms: dict[str, float]


def _dependency_block(msgtype: str, text: str) -> str:
    pkg, _, name = msgtype.split("/")
    return f"{_SEPARATOR}\nMSG: {pkg}/{name}\n{text}"


@cache
def frame_msgdef() -> str:
    """Return the ros2msg schema text of AffordanceFrame: its definition, then each dependency."""
    std = ros2_store()
    parts = [MSG_TEXTS[FRAME_MSGTYPE].rstrip("\n")]
    for msgtype in (OBJECT_MSGTYPE, TIMING_MSGTYPE):
        parts.append(_dependency_block(msgtype, MSG_TEXTS[msgtype].rstrip("\n")))
    for msgtype in (
        "std_msgs/msg/Header",
        "builtin_interfaces/msg/Time",
        "geometry_msgs/msg/Point",
    ):
        text = ros2_msgdef(std, msgtype).split(_SEPARATOR)[0].rstrip("\n")
        parts.append(_dependency_block(msgtype, text))
    return "\n".join(parts) + "\n"


@cache
def afford_typestore() -> Any:
    """Return a ROS 2 Humble typestore with the afford_logs message types registered."""
    from rosbags.typesys import get_types_from_msg

    store = ros2_store()
    types: dict[str, Any] = {}
    for msgtype, text in MSG_TEXTS.items():
        types.update(get_types_from_msg(text, msgtype))
    store.register(types)
    return store


def label_field_names(labels: Sequence[str]) -> list[str]:
    """Return the /afford/points field name of each label's score: spaces and symbols as '_'.

    A name that would clash with a fixed field (x, y, z, object_id, ...) or an earlier label
    gets a ``_score`` suffix (and a number if still taken).
    """
    taken = set(POINT_FIELDS) | {PIXEL_FIELD}
    out: list[str] = []
    for label in labels:
        name = re.sub(r"[^0-9A-Za-z_]", "_", label.strip()) or "label"
        if name[0].isdigit():
            name = "_" + name
        if name in taken:
            name += "_score"
        base, k = name, 2
        while name in taken:
            name, k = f"{base}{k}", k + 1
        taken.add(name)
        out.append(name)
    return out


def encode_frame(frame: FrameSummary) -> bytes:
    """Return the ROS 2 CDR bytes of an ``afford_logs/msg/AffordanceFrame``."""
    store = afford_typestore()
    t = store.types
    sec, nanosec = split_ns(frame.stamp_ns)
    stamp = t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)

    def point(v: NDArray[np.float32]) -> Any:
        return t["geometry_msgs/msg/Point"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    objects = [
        t[OBJECT_MSGTYPE](
            id=int(o.id),
            centroid=point(o.centroid),
            box_min=point(o.box_min),
            box_max=point(o.box_max),
            point_count=int(o.point_count),
            sample_count=int(o.sample_count),
            label_fraction=np.asarray(o.label_fraction, np.float32),
            label_max_score=np.asarray(o.label_max_score, np.float32),
            dominant_label=o.dominant_label,
            dominant_fraction=float(o.dominant_fraction),
        )
        for o in frame.objects
    ]
    msg = t[FRAME_MSGTYPE](
        header=t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame.frame_id),
        frame_index=int(frame.frame_index),
        labels=list(frame.labels),
        label_fields=list(frame.label_fields),
        objects=objects,
        timings=[t[TIMING_MSGTYPE](name=k, ms=float(v)) for k, v in frame.timings_ms.items()],
    )
    return bytes(store.serialize_cdr(msg, FRAME_MSGTYPE))


def frame_from_msg(msg: Any) -> FrameSummary:
    """Turn a decoded AffordanceFrame (rosbags or mcap_ros2 object) into a :class:`FrameSummary`."""

    def vec(p: Any) -> NDArray[np.float32]:
        return np.array([p.x, p.y, p.z], np.float32)

    objects = tuple(
        ObjectSummary(
            id=int(o.id),
            centroid=vec(o.centroid),
            box_min=vec(o.box_min),
            box_max=vec(o.box_max),
            point_count=int(o.point_count),
            sample_count=int(o.sample_count),
            label_fraction=np.asarray(o.label_fraction, np.float32),
            label_max_score=np.asarray(o.label_max_score, np.float32),
            dominant_label=str(o.dominant_label),
            dominant_fraction=float(o.dominant_fraction),
        )
        for o in msg.objects
    )
    return FrameSummary(
        stamp_ns=header_stamp_ns(msg.header),
        frame_id=str(msg.header.frame_id),
        frame_index=int(msg.frame_index),
        labels=tuple(str(x) for x in msg.labels),
        label_fields=tuple(str(x) for x in msg.label_fields),
        objects=objects,
        timings_ms={str(s.name): float(s.ms) for s in msg.timings},
    )


def decode_frame(cdr: bytes | memoryview) -> FrameSummary:
    """Decode the CDR bytes of an AffordanceFrame."""
    return frame_from_msg(afford_typestore().deserialize_cdr(cdr, FRAME_MSGTYPE))


def encode_points(
    *,
    points: NDArray[np.float32],
    object_id: NDArray[np.uint16],
    affordance_id: NDArray[np.uint8],
    scores: NDArray[np.float32],
    label_fields: Sequence[str],
    pixel_index: NDArray[np.int64],
    frame_id: str,
    stamp_ns: int,
) -> bytes:
    """Return the CDR of ``/afford/points`` (N points; ``scores`` (N, L) per label).

    Fields: x, y, z (float32), object_id (uint16), affordance_id (uint8, into the frame's
    labels), score (float32, the probability of that label), one float32 per label, and
    pixel_index (uint32, row * width + col in the depth image).
    """
    from afford_logs.io.pointcloud2 import encode_pointcloud2

    n = len(points)
    scores = np.asarray(scores, np.float32).reshape(n, len(label_fields))
    aff = np.asarray(affordance_id, np.uint8)
    fields: dict[str, NDArray[Any]] = {
        "object_id": np.asarray(object_id, np.uint16),
        "affordance_id": aff,
        "score": scores[np.arange(n), aff.astype(np.int64)] if n else np.zeros(0, np.float32),
    }
    for k, name in enumerate(label_fields):
        fields[name] = np.ascontiguousarray(scores[:, k])
    fields[PIXEL_FIELD] = np.asarray(pixel_index, np.uint32)
    return encode_pointcloud2(points=points, fields=fields, frame_id=frame_id, stamp_ns=stamp_ns)


def points_fields(cloud: NDArray[Any], label_fields: Sequence[str]) -> dict[str, NDArray[Any]]:
    """Split a decoded /afford/points structured array into plain arrays (scores (N, L))."""
    names = cloud.dtype.names or ()
    missing = [n for n in (*POINT_FIELDS, *label_fields) if n not in names]
    if missing:
        from afford_logs.errors import RecordingError

        raise RecordingError(
            f"{POINTS_TOPIC} lacks fields {missing}: not written by afford-logs infer"
        )
    out: dict[str, NDArray[Any]] = {
        "points": np.stack([cloud["x"], cloud["y"], cloud["z"]], axis=1).astype(np.float32),
        "object_id": cloud["object_id"].astype(np.int64),
        "affordance_id": cloud["affordance_id"].astype(np.int64),
        "score": cloud["score"].astype(np.float32),
        "scores": np.stack([cloud[n] for n in label_fields], axis=1).astype(np.float32)
        if label_fields
        else np.zeros((len(cloud), 0), np.float32),
    }
    if PIXEL_FIELD in names:
        out["pixel_index"] = cloud[PIXEL_FIELD].astype(np.int64)
    return out


def summarize_labels(
    labels: Sequence[str], label_ids: NDArray[np.int64], scores: NDArray[np.float32]
) -> tuple[NDArray[np.float32], NDArray[np.float32], str, float]:
    """Return (label_fraction (L,), label_max_score (L,), dominant_label, dominant_fraction).

    The dominant label is the one with the largest share of points among the labels other than
    "none"; "none" when no point prefers another label.
    """
    n_labels = len(labels)
    count = max(len(label_ids), 1)
    fraction = (np.bincount(label_ids, minlength=n_labels)[:n_labels] / count).astype(np.float32)
    max_score = (
        scores.max(axis=0).astype(np.float32) if len(scores) else np.zeros(n_labels, np.float32)
    )
    real = [i for i, name in enumerate(labels) if name.lower() != "none"]
    best = max(real, key=lambda i: fraction[i]) if real else n_labels - 1
    if fraction[best] <= 0:
        none = [i for i, name in enumerate(labels) if name.lower() == "none"]
        best = none[0] if none else best
    return fraction, max_score, labels[best], float(fraction[best])


def timings_dict(stages: Mapping[str, float]) -> dict[str, float]:
    """Return stage -> ms in the fixed stage order (unknown stages last)."""
    order = ("deproject", "localize", "sample", "model", "write")
    keys = [k for k in order if k in stages] + [k for k in stages if k not in order]
    return {k: float(stages[k]) for k in keys}
