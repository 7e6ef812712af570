"""Object crops: the one path from points to what the model sees, and back.

:func:`crop_object` samples an object's points by farthest point sampling (2048, FPS order)
and normalises the sample as the training data (centroid, unit sphere); :func:`map_to_points`
carries per-sample values (the model's scores) back to every point of the object.
:class:`FrameCropper` does the per-frame part in front of it: deproject the depth image,
localize the objects, give them tracker ids, crop each. ``infer`` and ``export`` crop frames
with it, ``predict`` crops a lone cloud with :func:`crop_object` (through
``Predictor.predict_points``), so all three see the same samples.
"""

from __future__ import annotations

import time
from collections.abc import MutableMapping

import numpy as np
from numpy.typing import NDArray

from afford_logs.geometry.localize import CentroidTracker, LocalizeConfig
from afford_logs.geometry.sample import NUM_POINTS, farthest_point_sample, nearest_index
from afford_logs.types import DepthFrame, ObjectCrop


def crop_object(
    points: NDArray[np.float32],
    *,
    rows: NDArray[np.int64] | None = None,
    object_id: int = 0,
    num_points: int = NUM_POINTS,
    map_back: bool = True,
) -> ObjectCrop:
    """Sample and normalise the object ``points[rows]`` (every row of ``points`` (N, 3) if None).

    ``map_back``: also find each point's nearest sample (``ObjectCrop.nearest``), so that
    :func:`map_to_points` is one gather; ``export`` has no answers to map and skips it.
    Raises ValueError when the object has no points.
    """
    from afford_logs.geometry.normalize import normalize_points

    cloud = np.asarray(points, np.float32).reshape(-1, 3)
    rows = np.arange(len(cloud), dtype=np.int64) if rows is None else np.asarray(rows, np.int64)
    obj = cloud[rows]  # (K, 3)
    sample = farthest_point_sample(obj, num_points)  # (S,)
    normalised, centroid, scale = normalize_points(obj[sample])
    nearest = nearest_index(obj, obj[sample]) if map_back else None
    return ObjectCrop(
        id=int(object_id),
        rows=rows,
        points=obj,
        sample=sample,
        normalised=normalised,
        centroid=centroid,
        scale=scale,
        nearest=nearest,
    )


def map_to_points(crop: ObjectCrop, values: NDArray) -> NDArray:
    """Give every point of ``crop`` (K,) the ``values`` (S, ...) of its nearest sampled point."""
    vals = np.asarray(values)
    if len(vals) != len(crop.sample):
        raise ValueError(f"values has {len(vals)} rows, the crop has {len(crop.sample)} samples")
    nearest = crop.nearest
    if nearest is None:
        nearest = nearest_index(crop.points, crop.points[crop.sample])
    return vals[nearest]


class FrameCropper:
    """Crop the objects of successive depth frames; object ids are tracked across calls."""

    def __init__(
        self, *, localize: LocalizeConfig | None = None, num_points: int = NUM_POINTS
    ) -> None:
        self.config = localize or LocalizeConfig()
        self.num_points = num_points
        self.tracker = CentroidTracker()

    def crops(
        self, frame: DepthFrame, timings: MutableMapping[str, float] | None = None
    ) -> tuple[NDArray[np.float32], NDArray[np.int64], list[ObjectCrop]]:
        """Deproject, localize and crop one frame; return (points, pixel_index, crops).

        ``points`` (N, 3) are the frame's valid points, ``pixel_index`` (N,) the flat index of
        each into the depth image, ``crops`` one per object, largest first, ``rows`` into
        ``points``. ``timings`` gets the milliseconds of the deproject, localize and sample
        stages.
        """
        from afford_logs.geometry.deproject import deproject
        from afford_logs.geometry.localize import localize

        t0 = time.perf_counter()
        points, pixel_index = deproject(frame.depth_m, frame.intrinsics)
        t1 = time.perf_counter()
        groups = localize(points, config=self.config).objects if len(points) else ()
        centroids = np.array([points[g].mean(axis=0) for g in groups], np.float32).reshape(-1, 3)
        ids = self.tracker.assign(centroids)
        t2 = time.perf_counter()
        crops = [
            crop_object(points, rows=rows, object_id=oid, num_points=self.num_points)
            for rows, oid in zip(groups, ids, strict=True)
        ]
        t3 = time.perf_counter()
        if timings is not None:
            timings["deproject"] = (t1 - t0) * 1e3
            timings["localize"] = (t2 - t1) * 1e3
            timings["sample"] = (t3 - t2) * 1e3
        return points, pixel_index, crops
