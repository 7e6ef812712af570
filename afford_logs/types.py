"""Shared value types, dependency-free but numpy: the records passed between subpackages.

Data flows recording -> io (DepthFrame) -> geometry (ObjectCrop) -> model (Prediction) ->
infer (FramePrediction) -> io.afford_msgs / viz, and back from an output MCAP into the same
FramePrediction for ``eval-recording`` and ``view``. Every type is a frozen dataclass; arrays
are not copied on construction.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray


class UpSource(StrEnum):
    """Where the object frame's "up" (z) came from (see :mod:`afford_logs.geometry.frame`).

    A closed set, written as its value into ``/afford/frame`` (``up_source``).
    """

    SUPPORT_PLANE = "support_plane"  # the normal of the plane the objects stand on
    ACCELEROMETER = "accelerometer"  # the recording's accelerometer (gravity's reaction)
    CAMERA = "camera"  # the camera's -y: no support plane and no accelerometer
    GIVEN = "given"  # given by the caller (``predict --up``)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of one image stream (pixels); distortion kept for the record."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion_model: str = "plumb_bob"
    distortion: tuple[float, ...] = ()

    def K(self) -> NDArray[np.float64]:  # noqa: N802 - the usual name
        """Return the 3x3 camera matrix."""
        return np.array(
            [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]], dtype=np.float64
        )


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """Per-pixel ground truth of a synthetic depth frame.

    ``object_ids`` (H, W) uint16: 0 = background (table, floor), k >= 1 = object k.
    ``affordance_ids`` (H, W) uint8: class id into :data:`afford_logs.labels.AFFORDANCES`
    (``none`` for background).
    """

    object_ids: NDArray[np.uint16]
    affordance_ids: NDArray[np.uint8]


@dataclass(frozen=True, eq=False)
class DepthFrame:
    """One depth image with everything needed to turn it into points.

    ``depth_m`` (H, W) float32 metres, invalid pixels 0. ``stamp_ns`` is the header stamp
    (device clock for SDK bags), ``log_time_ns`` the recording's own time of the message.
    ``T_color_depth`` (4, 4) maps points of the depth optical frame into the colour optical
    frame, when known. ``accel_mps2`` (3,): the recording's accelerometer around this frame
    (mean of its samples), in the depth optical frame, m/s^2; at rest it is the reaction to
    gravity and points up. None when the recording has no accelerometer stream.
    """

    index: int
    topic: str
    frame_id: str
    stamp_ns: int
    log_time_ns: int
    depth_m: NDArray[np.float32]
    intrinsics: Intrinsics
    depth_scale: float = 0.001
    color: NDArray[np.uint8] | None = None
    color_intrinsics: Intrinsics | None = None
    color_frame_id: str | None = None
    T_color_depth: NDArray[np.float64] | None = None
    ground_truth: GroundTruth | None = None
    accel_mps2: NDArray[np.float64] | None = None


@dataclass(frozen=True, eq=False)
class ObjectCrop:
    """One object's points, sampled and normalised the way the model takes them.

    ``rows`` (K,) int64: the object's rows in the cloud it was cut from (a frame's valid
    points; every row for a lone cloud). ``points`` (K, 3) float32: those points, camera
    optical frame. ``sample`` (S,) int64: rows of ``points`` chosen by farthest point sampling,
    the first 512 in greedy FPS order (S = 2048; rows repeat when K < S). ``normalised``
    (S, 3) float32: ``R_cam_object.T @ (points[sample] - centroid) / scale``, the sample in the
    object frame (:mod:`afford_logs.geometry.frame`) with the training normalisation, which
    ``centroid`` (3,) float32, ``scale`` and ``R_cam_object`` (3, 3) float64 undo.
    ``up_source`` says where the object frame's z came from. ``id``: the tracker's object id
    (1, 2, ...), 0 for a cloud that has none. ``nearest`` (K,) int64: the row of ``sample``
    nearest to each point, what carries the model's answers back; found with the sampling
    (geometry work, off the model's path), None when the crop was cut without it.
    ``structure``: the model's neighbourhoods of ``normalised``
    (:func:`afford_logs.geometry.neighbours.cloud_structure`) where they were computed with
    the crop (infer's geometry worker), else None (the model computes them).
    """

    id: int
    rows: NDArray[np.int64]
    points: NDArray[np.float32]
    sample: NDArray[np.int64]
    normalised: NDArray[np.float32]
    centroid: NDArray[np.float32]
    scale: float
    R_cam_object: NDArray[np.float64]
    up_source: UpSource
    nearest: NDArray[np.int64] | None = None
    structure: dict[str, NDArray[Any]] | None = None

    @property
    def sample_count(self) -> int:
        """Number of distinct points the model saw (fewer than S when K < S)."""
        return len(np.unique(self.sample))


@dataclass(frozen=True, eq=False)
class Prediction:
    """The model's answer on one crop, carried to every point of it.

    ``scores`` (K, L) float32: probabilities over ``labels`` (each row sums to 1), row i for
    ``crop.points[i]``; ``label_ids`` (K,) int64: the arg-max of each row, into ``labels``.
    """

    labels: tuple[str, ...]
    crop: ObjectCrop
    scores: NDArray[np.float32]
    label_ids: NDArray[np.int64]


STAGES: tuple[str, ...] = ("deproject", "localize", "sample", "model", "write")
"""The per-frame stages of ``infer``, in order: the keys of :attr:`FramePrediction.timings_ms`.

``sample`` holds FPS, normalisation and mapping back; ``write`` (encoding and writing the
frame's own messages) comes after the frame's ``/afford/frame`` is encoded, so only the run
summary and the Rerun recording have it.
"""


@dataclass(frozen=True, eq=False)
class ObjectPrediction:
    """What one frame says about one object: where it is and how its points are labelled.

    ``centroid``, ``box_min``, ``box_max`` (3,) float32: mean and axis-aligned box of all the
    object's points (camera optical frame). ``label_fraction`` (L,) float32: share of the points
    whose arg-max is each label; ``label_max_score`` (L,) float32: the highest probability of
    each label on any point. ``dominant_label``: the label with the largest share among those
    other than ``none`` (``none`` when no point prefers another), ``dominant_fraction`` its share.
    ``R_cam_object`` (3, 3): the object frame the model saw the object in (columns: its axes in
    the camera frame, origin the centroid), ``up_source`` where its z came from; None when not
    known (an output written before the object frame).
    """

    id: int
    centroid: NDArray[np.float32]
    box_min: NDArray[np.float32]
    box_max: NDArray[np.float32]
    point_count: int
    sample_count: int
    label_fraction: NDArray[np.float32]
    label_max_score: NDArray[np.float32]
    dominant_label: str
    dominant_fraction: float
    R_cam_object: NDArray[np.float64] | None = None
    up_source: UpSource | None = None


@dataclass(frozen=True, eq=False)
class FramePrediction:
    """One depth frame's objects and per-point predictions (``/afford/frame`` + ``/afford/points``).

    ``stamp_ns`` and ``frame_id`` are the depth image's header, ``log_time_ns`` the depth
    message's log time (both channels are written at it), ``frame_index`` the frame's index in
    the recording. Per point, object after object: ``points`` (M, 3) float32 camera optical
    frame, ``object_ids`` (M,) int64, ``affordance_ids`` (M,) int64 into ``labels``, ``scores``
    (M, L) float32 over ``labels`` (each row sums to 1), ``pixel_index`` (M,) int64 flat index
    into the depth image (None when unknown). ``objects`` in the order found (largest first);
    ``timings_ms`` stage -> milliseconds in :data:`STAGES` order. ``up`` (3,): the frame's
    "up" in the camera frame (the z of its objects' frames) and ``up_source`` where it came
    from; None when not known.
    """

    frame_index: int
    stamp_ns: int
    log_time_ns: int
    frame_id: str
    labels: tuple[str, ...]
    objects: tuple[ObjectPrediction, ...]
    points: NDArray[np.float32]
    object_ids: NDArray[np.int64]
    affordance_ids: NDArray[np.int64]
    scores: NDArray[np.float32]
    pixel_index: NDArray[np.int64] | None = None
    timings_ms: dict[str, float] = field(default_factory=dict)
    up: NDArray[np.float64] | None = None
    up_source: UpSource | None = None

    def select(self, keep: NDArray[np.bool_]) -> FramePrediction:
        """Return the same frame with only the points where ``keep`` (M,) is true."""
        return replace(
            self,
            points=self.points[keep],
            object_ids=self.object_ids[keep],
            affordance_ids=self.affordance_ids[keep],
            scores=self.scores[keep],
            pixel_index=self.pixel_index[keep] if self.pixel_index is not None else None,
        )
