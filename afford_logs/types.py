"""Shared value types, dependency-free but numpy: the records passed between subpackages.

Data flows recording -> io (DepthFrame) -> geometry (ObjectCrop) -> model (Prediction) ->
io.mcap_out / viz. Every type is a frozen dataclass; arrays are not copied on construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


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
    frame, when known.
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


@dataclass(frozen=True, eq=False)
class ObjectCrop:
    """One object's points, sampled and normalised the way the model takes them.

    ``rows`` (K,) int64: the object's rows in the cloud it was cut from (a frame's valid
    points; every row for a lone cloud). ``points`` (K, 3) float32: those points, camera
    optical frame. ``sample`` (S,) int64: rows of ``points`` chosen by farthest point sampling,
    the first 512 in greedy FPS order (S = 2048; rows repeat when K < S). ``normalised``
    (S, 3) float32: ``(points[sample] - centroid) / scale``, the training normalisation, which
    ``centroid`` (3,) float32 and ``scale`` undo. ``id``: the tracker's object id (1, 2, ...),
    0 for a cloud that has none.
    """

    id: int
    rows: NDArray[np.int64]
    points: NDArray[np.float32]
    sample: NDArray[np.int64]
    normalised: NDArray[np.float32]
    centroid: NDArray[np.float32]
    scale: float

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
