"""Object crops: the one path from points to what the model sees, and back.

:func:`crop_object` samples an object's points by farthest point sampling (2048, FPS order),
rotates the sample into the object frame (:mod:`afford_logs.geometry.frame`) and normalises it
as the training data (centroid, unit sphere); :func:`map_to_points` carries per-sample values
(the model's scores) back to every point of the object. :class:`FrameCropper` does the
per-frame part in front of it: deproject the depth image, localize the objects and their
support plane, give them tracker ids, pick the frame's "up", crop each. ``infer``, ``export``
and ``synth dataset --task scan`` crop frames with it, ``predict`` crops a lone cloud with
:func:`crop_object` (through ``Predictor.predict_points``), so all of them see the same samples.
"""

from __future__ import annotations

import time
from collections.abc import MutableMapping
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from afford_logs.geometry.localize import (
    CentroidTracker,
    LocalizeConfig,
    PixelGrid,
    column_mean,
    take_rows,
)
from afford_logs.geometry.sample import NUM_POINTS, farthest_point_sample, nearest_sample
from afford_logs.labels import NONE_ID
from afford_logs.types import DepthFrame, GroundTruth, ObjectCrop, UpSource


def crop_object(
    points: NDArray[np.float32],
    *,
    rows: NDArray[np.int64] | None = None,
    object_id: int = 0,
    num_points: int = NUM_POINTS,
    rotation: ArrayLike | None = None,
    up_source: UpSource = UpSource.GIVEN,
    map_back: bool = True,
) -> ObjectCrop:
    """Sample and normalise the object ``points[rows]`` (every row of ``points`` (N, 3) if None).

    ``rotation``: ``R_cam_object`` (3, 3) of the object frame
    (:func:`afford_logs.geometry.frame.object_rotation`); None keeps the cloud's own axes (a
    cloud already z-up). ``up_source`` is recorded in the crop. ``map_back``: also find each
    point's nearest sample (``ObjectCrop.nearest``), so that :func:`map_to_points` is one
    gather; ``export`` has no answers to map and skips it. Raises ValueError when the object
    has no points.
    """
    from afford_logs.geometry.normalize import normalize_points

    cloud = np.asarray(points, np.float32).reshape(-1, 3)
    rows = np.arange(len(cloud), dtype=np.int64) if rows is None else np.asarray(rows, np.int64)
    R = np.eye(3) if rotation is None else np.asarray(rotation, np.float64).reshape(3, 3)
    obj = take_rows(cloud, rows)  # (K, 3)
    sample = farthest_point_sample(obj, num_points)  # (S,)
    normalised, centroid, scale = normalize_points(take_rows(obj, sample))
    nearest = nearest_sample(obj, sample) if map_back else None
    if rotation is not None:
        # a rotation about the centroid keeps the mean at 0 and the radius at 1
        normalised = (normalised.astype(np.float64) @ R).astype(np.float32)  # rows: R.T @ p
    return ObjectCrop(
        id=int(object_id),
        rows=rows,
        points=obj,
        sample=sample,
        normalised=normalised,
        centroid=centroid,
        scale=scale,
        R_cam_object=R,
        up_source=UpSource(up_source),
        nearest=nearest,
    )


def map_to_points(crop: ObjectCrop, values: NDArray) -> NDArray:
    """Give every point of ``crop`` (K,) the ``values`` (S, ...) of its nearest sampled point."""
    vals = np.asarray(values)
    if len(vals) != len(crop.sample):
        raise ValueError(f"values has {len(vals)} rows, the crop has {len(crop.sample)} samples")
    nearest = crop.nearest
    if nearest is None:
        nearest = nearest_sample(crop.points, crop.sample)
    return vals[nearest]


def sample_labels(
    crop: ObjectCrop, *, pixel_index: NDArray[np.int64], ground_truth: GroundTruth
) -> NDArray[np.uint8]:
    """Return the ground-truth class (S,) uint8 of each sampled point of ``crop``.

    ``pixel_index`` (N,) is the depth pixel of each row of the frame's cloud (as
    :meth:`FrameCropper.crops` returns it); the class is the frame's ground-truth affordance
    image at that pixel, ``none`` for table, floor and walls.
    """
    flat = np.asarray(ground_truth.affordance_ids).reshape(-1)
    pix = np.asarray(pixel_index, np.int64)[crop.rows[crop.sample]]
    labels = flat[pix].astype(np.uint8)
    background = np.asarray(ground_truth.object_ids).reshape(-1)[pix] == 0
    labels[background] = NONE_ID
    return labels


@dataclass(frozen=True)
class Located:
    """One frame's objects, localized and tracked, not yet sampled (:meth:`FrameCropper.locate`).

    ``points`` (N, 3) the frame's valid points, ``pixel_index`` (N,) their depth pixels (empty
    for a cloud not from a depth image), ``objects`` the rows of each object, largest first,
    ``centroids`` (K, 3) theirs, ``ids`` their tracker ids (0 until tracked), ``up`` /
    ``up_source`` the frame's "up" (camera frame).
    """

    points: NDArray[np.float32]
    pixel_index: NDArray[np.int64]
    objects: tuple[NDArray[np.int64], ...]
    centroids: NDArray[np.float32]
    ids: tuple[int, ...]
    up: NDArray[np.float64]
    up_source: UpSource


class FrameCropper:
    """Crop the objects of successive depth frames; object ids are tracked across calls.

    ``map_back`` False: the crops carry no ``nearest`` (for export and the scan dataset, which
    keep the samples only; :func:`map_to_points` would still work, computing it then).

    ``last_up`` / ``last_up_source``: the "up" (camera frame) and its source of the last
    frame cropped, which every crop of that frame shares.
    """

    def __init__(
        self,
        *,
        localize: LocalizeConfig | None = None,
        num_points: int = NUM_POINTS,
        map_back: bool = True,
    ) -> None:
        from afford_logs.geometry.frame import CAMERA_UP

        self.config = localize or LocalizeConfig()
        self.num_points = num_points
        self.map_back = map_back  # see crop_object: False where nothing is mapped back
        self.tracker = CentroidTracker()
        self.last_up: NDArray[np.float64] = CAMERA_UP.copy()
        self.last_up_source = UpSource.CAMERA

    def crops(
        self, frame: DepthFrame, timings: MutableMapping[str, float] | None = None
    ) -> tuple[NDArray[np.float32], NDArray[np.int64], list[ObjectCrop]]:
        """Deproject, localize and crop one frame; return (points, pixel_index, crops).

        ``points`` (N, 3) are the frame's valid points, ``pixel_index`` (N,) the flat index of
        each into the depth image, ``crops`` one per object, largest first, ``rows`` into
        ``points``, each in the frame's object frame (the support plane's normal, else the
        frame's accelerometer, else the camera's -y). ``timings`` gets the milliseconds of the
        deproject, localize and sample stages. The same as :meth:`sample` of :meth:`locate`.
        """
        located = self.locate(frame, timings)
        return located.points, located.pixel_index, self.sample(located, timings)

    def locate(
        self,
        frame: DepthFrame,
        timings: MutableMapping[str, float] | None = None,
        *,
        track: bool = True,
    ) -> Located:
        """Deproject and localize one frame, give its objects tracker ids (the first half of
        :meth:`crops`; frames must come in order). ``timings``: deproject and localize ms.
        ``track`` False: ids 0 and the tracker untouched (the frame is tracked later, by
        :meth:`track`, wherever the frames come together in order)."""
        from afford_logs.geometry.deproject import deproject

        t0 = time.perf_counter()
        points, pixel_index = deproject(frame.depth_m, frame.intrinsics)
        if timings is not None:
            timings["deproject"] = (time.perf_counter() - t0) * 1e3
        # deproject's pixels come in raster order
        grid = PixelGrid(index=pixel_index, shape=frame.depth_m.shape[:2], ascending=True)
        located = self.locate_points(
            points, grid=grid, accel_mps2=frame.accel_mps2, timings=timings, track=track
        )
        return replace(located, pixel_index=pixel_index)

    def crop_points(
        self,
        points: NDArray[np.float32],
        *,
        grid: PixelGrid | None = None,
        accel_mps2: ArrayLike | None = None,
        timings: MutableMapping[str, float] | None = None,
    ) -> list[ObjectCrop]:
        """Localize and crop the objects of one frame's cloud ``points`` (N, 3), camera frame.

        ``grid``: where the points are on their depth image, for the image localizer; a cloud
        without one (not from a depth image) is localized by DBSCAN whatever the config says.
        ``accel_mps2`` (3,): the frame's accelerometer reading in the same frame, if any.
        ``timings`` gets the milliseconds of the localize and sample stages.
        """
        located = self.locate_points(points, grid=grid, accel_mps2=accel_mps2, timings=timings)
        return self.sample(located, timings)

    def locate_points(
        self,
        points: NDArray[np.float32],
        *,
        grid: PixelGrid | None = None,
        accel_mps2: ArrayLike | None = None,
        timings: MutableMapping[str, float] | None = None,
        track: bool = True,
    ) -> Located:
        """The first half of :meth:`crop_points`: localize, track (see :meth:`locate`), pick
        the frame's "up"."""
        from afford_logs.geometry.frame import frame_up
        from afford_logs.geometry.localize import Localization, Localizer, localize

        config = self.config
        if grid is None and config.localizer is Localizer.IMAGE:
            config = replace(config, localizer=Localizer.DBSCAN)

        t1 = time.perf_counter()
        found = localize(points, config=config, grid=grid) if len(points) else Localization(())
        centroids = np.array([column_mean(take_rows(points, g)) for g in found.objects], np.float32)
        up, source = frame_up(found, accel_mps2=accel_mps2)
        located = Located(
            points=points,
            pixel_index=np.zeros(0, np.int64),
            objects=tuple(found.objects),
            centroids=centroids.reshape(-1, 3),
            ids=(0,) * len(found.objects),
            up=up,
            up_source=source,
        )
        if track:
            located = self.track(located)
        if timings is not None:
            timings["localize"] = (time.perf_counter() - t1) * 1e3
        return located

    def track(self, located: Located) -> Located:
        """``located`` with its objects' tracker ids (see :meth:`assign_ids`)."""
        ids = self.assign_ids(located.centroids, up=located.up, up_source=located.up_source)
        return replace(located, ids=ids)

    def assign_ids(
        self, centroids: NDArray[np.float32], *, up: NDArray[np.float64], up_source: UpSource
    ) -> tuple[int, ...]:
        """Tracker ids of a frame's objects from their ``centroids`` (K, 3) (frames must come
        here in order); records the frame's "up" as ``last_up``."""
        ids = self.tracker.assign(centroids)
        self.last_up, self.last_up_source = up, up_source
        return tuple(int(i) for i in ids)

    def sample(
        self, located: Located, timings: MutableMapping[str, float] | None = None
    ) -> list[ObjectCrop]:
        """The second half of :meth:`crops`: sample and normalise each located object. Keeps no
        state, so it may run on another thread than :meth:`locate`. ``timings``: sample ms."""
        from afford_logs.geometry.frame import object_rotation

        t2 = time.perf_counter()
        rotation = object_rotation(up=located.up)
        crops = [
            crop_object(
                located.points,
                rows=rows,
                object_id=oid,
                num_points=self.num_points,
                rotation=rotation,
                up_source=located.up_source,
                map_back=self.map_back,
            )
            for rows, oid in zip(located.objects, located.ids, strict=True)
        ]
        if timings is not None:
            timings["sample"] = (time.perf_counter() - t2) * 1e3
        return crops
