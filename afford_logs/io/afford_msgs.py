"""The channels afford-logs infer adds, ``/afford/frame`` and ``/afford/points``, as bytes.

One frame's prediction is one :class:`afford_logs.types.FramePrediction`: :func:`encode_points`
and :func:`encode_frame` turn it into the CDR of the two messages, :func:`decode_prediction`
turns the two decoded messages back into it (``eval-recording`` and ``view`` read it so).

The message definitions are the ``.msg`` files under ``schemas/afford_logs/msg/`` at the top of
the repository (the published, canonical copies, next to ``schemas/README.md``). They are also
embedded here, byte for byte, because an installed wheel carries no ``schemas/`` folder and a
build-time copy would be a second source of truth; ``tests/test_infer.py`` checks that the
embedded texts equal the files. Encoding uses a rosbags ROS 2 typestore with these types
registered; the ros2msg schema written into MCAP is the frame definition followed by its
dependencies, in the format Foxglove, Rerun and mcap_ros2 read.
"""

from __future__ import annotations

import hashlib
import re
import unicodedata
from collections.abc import Sequence
from functools import cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.io.ros import ros2_msgdef, ros2_store
from afford_logs.io.ros_msgs import header_stamp_ns, matrix_to_quat, quat_to_matrix, split_ns
from afford_logs.types import FramePrediction, ObjectPrediction, UpSource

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
#: longest /afford/points field name made from a label (longer ones are cut and hashed)
MAX_FIELD_NAME = 64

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

# point field name in /afford/points of each label's score (the label as an ASCII
# identifier: symbols as '_', accents folded, other text hashed; see schemas/README.md)
string[] label_fields

# the objects found in this frame, largest first
AffordanceObject[] objects

# milliseconds spent on this frame, one entry per pipeline stage
StageTiming[] timings

# this frame's up in header.frame_id (unit vector: the z of every object frame), and where it
# came from: support_plane, accelerometer or camera (see AffordanceObject.up_source)
geometry_msgs/Vector3 up
string up_source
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

# the object frame the model saw this object in (schemas/README.md): z up, away from the
# support; x the camera's horizontal view direction; origin the centroid. Its orientation in
# header.frame_id: the rotation from the object frame to the camera optical frame
geometry_msgs/Quaternion orientation

# where the object frame's up (z) came from: support_plane (the plane the objects stand on),
# accelerometer (the recording's), camera (the camera's -y: neither was available)
string up_source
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
        "geometry_msgs/msg/Quaternion",
        "geometry_msgs/msg/Vector3",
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

    Labels are free text, field names are ASCII identifiers. Accents fold to their letter
    (``café`` -> ``cafe``); a label with characters that have no ASCII form (``把手``) becomes
    what is left of it plus eight hex digits of its SHA-1 (``label_ec27dd7e``), and so does one
    longer than :data:`MAX_FIELD_NAME` characters: the same label always gives the same field,
    and two such labels do not share one. A name that would clash with a fixed field (x, y, z,
    object_id, ...) or an earlier label gets a ``_score`` suffix (and a number if still taken).
    The names are written into ``/afford/frame`` (``label_fields``), so readers never guess.
    """
    taken = set(POINT_FIELDS) | {PIXEL_FIELD}
    out: list[str] = []
    for label in labels:
        text = label.strip()
        folded = "".join(
            c for c in unicodedata.normalize("NFKD", text) if not unicodedata.combining(c)
        )
        name = re.sub(r"[^0-9A-Za-z_]", "_", folded) or "label"
        if not folded.isascii() or len(name) > MAX_FIELD_NAME:
            stem = re.sub(r"_+", "_", name).strip("_")[: MAX_FIELD_NAME - 9] or "label"
            name = f"{stem}_{hashlib.sha1(text.encode()).hexdigest()[:8]}"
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


def _object_fields(obj: Any, *, point: Any) -> dict[str, Any]:
    """The fields of an AffordanceObject, from a message or an ObjectPrediction (same names).

    ``point`` converts a centroid or box corner to the other side's type; one list of fields
    serves encoding and decoding.
    """
    return {
        "id": int(obj.id),
        "centroid": point(obj.centroid),
        "box_min": point(obj.box_min),
        "box_max": point(obj.box_max),
        "point_count": int(obj.point_count),
        "sample_count": int(obj.sample_count),
        "label_fraction": np.asarray(obj.label_fraction, np.float32),
        "label_max_score": np.asarray(obj.label_max_score, np.float32),
        "dominant_label": str(obj.dominant_label),
        "dominant_fraction": float(obj.dominant_fraction),
    }


def _up_source(value: Any) -> UpSource | None:
    """The UpSource of a decoded ``up_source`` string; None for "" or an unknown word."""
    text = str(value or "")
    return UpSource(text) if text in set(UpSource) else None


def encode_frame(prediction: FramePrediction) -> bytes:
    """Return the ROS 2 CDR bytes of the ``/afford/frame`` AffordanceFrame of a prediction.

    An object (or frame) whose object frame is not known is written with the identity
    orientation, a zero ``up`` and an empty ``up_source``.
    """
    store = afford_typestore()
    t = store.types
    sec, nanosec = split_ns(prediction.stamp_ns)
    stamp = t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)

    def point(v: NDArray[np.float32]) -> Any:
        return t["geometry_msgs/msg/Point"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def obj(o: ObjectPrediction) -> Any:
        R = np.eye(3) if o.R_cam_object is None else np.asarray(o.R_cam_object, np.float64)
        x, y, z, w = matrix_to_quat(R)
        return t[OBJECT_MSGTYPE](
            **_object_fields(o, point=point),
            orientation=t["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
            up_source=str(o.up_source or ""),
        )

    up = np.zeros(3) if prediction.up is None else np.asarray(prediction.up, np.float64)
    msg = t[FRAME_MSGTYPE](
        header=t["std_msgs/msg/Header"](stamp=stamp, frame_id=prediction.frame_id),
        frame_index=int(prediction.frame_index),
        labels=list(prediction.labels),
        label_fields=label_field_names(prediction.labels),
        objects=[obj(o) for o in prediction.objects],
        timings=[t[TIMING_MSGTYPE](name=k, ms=float(v)) for k, v in prediction.timings_ms.items()],
        up=t["geometry_msgs/msg/Vector3"](x=float(up[0]), y=float(up[1]), z=float(up[2])),
        up_source=str(prediction.up_source or ""),
    )
    return bytes(store.serialize_cdr(msg, FRAME_MSGTYPE))


def _decode_object(o: Any) -> ObjectPrediction:
    """An ObjectPrediction from a decoded AffordanceObject (older ones lack the object frame)."""

    def vec(p: Any) -> NDArray[np.float32]:
        return np.array([p.x, p.y, p.z], np.float32)

    source = _up_source(getattr(o, "up_source", ""))
    q = getattr(o, "orientation", None)
    R = None if q is None or source is None else quat_to_matrix(q.x, q.y, q.z, q.w)
    return ObjectPrediction(**_object_fields(o, point=vec), R_cam_object=R, up_source=source)


def encode_points(prediction: FramePrediction) -> bytes:
    """Return the CDR of the ``/afford/points`` PointCloud2 of a prediction (M points).

    Fields: x, y, z (float32), object_id (uint16), affordance_id (uint8, into the frame's
    labels), score (float32, the probability of that label), one float32 per label, and
    pixel_index (uint32, row * width + col in the depth image) when known.
    """
    from afford_logs.io.pointcloud2 import encode_pointcloud2

    n = len(prediction.points)
    scores = np.asarray(prediction.scores, np.float32).reshape(n, len(prediction.labels))
    aff = np.asarray(prediction.affordance_ids, np.int64)
    fields: dict[str, NDArray[Any]] = {
        "object_id": np.asarray(prediction.object_ids, np.uint16),
        "affordance_id": aff.astype(np.uint8),
        "score": scores[np.arange(n), aff] if n else np.zeros(0, np.float32),
    }
    for k, name in enumerate(label_field_names(prediction.labels)):
        fields[name] = np.ascontiguousarray(scores[:, k])
    if prediction.pixel_index is not None:
        fields[PIXEL_FIELD] = np.asarray(prediction.pixel_index, np.uint32)
    return encode_pointcloud2(
        points=prediction.points,
        fields=fields,
        frame_id=prediction.frame_id,
        stamp_ns=prediction.stamp_ns,
    )


def decode_prediction(
    points_msg: Any,
    frame_msg: Any | None,
    *,
    log_time_ns: int = 0,
    labels: Sequence[str] = (),
    label_fields: Sequence[str] = (),
) -> FramePrediction:
    """Join a decoded ``/afford/points`` PointCloud2 and its ``/afford/frame`` into one prediction.

    Both are decoded messages (rosbags or mcap_ros2 objects) of the same frame; ``log_time_ns``
    is their MCAP log time. Without ``frame_msg`` (a cloud whose frame message is missing) the
    prediction has no objects and no timings, its header is the cloud's, and ``labels`` and
    ``label_fields`` say how to read the scores. RecordingError when fields are missing.
    """
    from afford_logs.errors import RecordingError
    from afford_logs.io.pointcloud2 import cloud_array_from_msg

    cloud = cloud_array_from_msg(points_msg, topic=POINTS_TOPIC)
    header = (frame_msg if frame_msg is not None else points_msg).header
    if frame_msg is not None:
        labels, label_fields = tuple(frame_msg.labels), tuple(frame_msg.label_fields)
    if len(label_fields) != len(labels):  # a frame that does not name them: the usual names
        label_fields = label_field_names(labels)
    names = cloud.dtype.names or ()
    missing = [n for n in (*POINT_FIELDS, *label_fields) if n not in names]
    if missing:
        raise RecordingError(
            f"{POINTS_TOPIC} lacks fields {missing}: not written by afford-logs infer"
        )

    objects = () if frame_msg is None else frame_msg.objects
    up_source = _up_source(getattr(frame_msg, "up_source", ""))
    up_msg = getattr(frame_msg, "up", None)
    return FramePrediction(
        frame_index=int(frame_msg.frame_index) if frame_msg is not None else -1,
        stamp_ns=header_stamp_ns(header),
        log_time_ns=int(log_time_ns),
        frame_id=str(header.frame_id),
        labels=tuple(str(x) for x in labels),
        objects=tuple(_decode_object(o) for o in objects),
        points=np.stack([cloud["x"], cloud["y"], cloud["z"]], axis=1).astype(np.float32),
        object_ids=cloud["object_id"].astype(np.int64),
        affordance_ids=cloud["affordance_id"].astype(np.int64),
        scores=np.stack([cloud[n] for n in label_fields], axis=1).astype(np.float32)
        if label_fields
        else np.zeros((len(cloud), 0), np.float32),
        pixel_index=cloud[PIXEL_FIELD].astype(np.int64) if PIXEL_FIELD in names else None,
        timings_ms={}
        if frame_msg is None
        else {str(s.name): float(s.ms) for s in frame_msg.timings},
        up=np.array([up_msg.x, up_msg.y, up_msg.z]) if up_source and up_msg else None,
        up_source=up_source,
    )
