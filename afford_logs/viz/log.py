"""``log_*`` functions: plain numpy arrays in, Rerun archetypes out, following Rerun's examples.

Entity tree (camera optical frame as the world: x right, y down, z forward)::

    world                     ViewCoordinates RDF, AnnotationContext (static)
    world/cloud               raw cloud, grey
    world/objects/points      object points, class_ids = affordance id (index into labels)
    world/objects/boxes       one Boxes3D per object: "#id label share%"
    world/objects/axes        the object frame of each object: x red, y green, z (up) blue
    world/scores/<label>      object points coloured by that label's score (viridis)
    world/camera/depth        Pinhole (static) + image: DepthImage
    world/camera/color        Transform3D + Pinhole (static) + image: Image
    images/color              colour image without calibration (no pinhole known)
    stats/objects             number of objects per frame
    timings/<stage>           milliseconds per stage

Class id i of the annotation context is ``labels[i]``; its colour is :func:`labels.color_of`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray

from afford_logs.labels import color_of
from afford_logs.types import Intrinsics

TIMELINE_FRAME = "frame"
TIMELINE_TIME = "time"  # Rerun reserves "log_time" for its own wall clock
GREY = (150, 150, 150)
# An epoch time of 1e17 ns is 1973: later stamps are wall clock, earlier ones a relative clock
# (RealSense SDK bags and synthetic recordings start near 0).
_EPOCH_THRESHOLD_NS = 100_000_000_000_000_000

# viridis at 9 evenly spaced stops (matplotlib's table), interpolated per channel
_VIRIDIS = np.array(
    [
        [68, 1, 84],
        [71, 44, 122],
        [59, 81, 139],
        [44, 113, 142],
        [33, 144, 141],
        [39, 173, 129],
        [92, 200, 99],
        [170, 220, 50],
        [253, 231, 37],
    ],
    dtype=np.float32,
)


def entity_name(label: str) -> str:
    """Return a label as an entity path part: lower case, blanks and slashes to '_'."""
    return re.sub(r"[^0-9A-Za-z_\-]+", "_", label.strip()).strip("_").lower() or "label"


def score_colors(scores: NDArray[np.floating]) -> NDArray[np.uint8]:
    """Map scores in [0, 1] (N,) to viridis RGB (N, 3) uint8."""
    s = np.clip(np.nan_to_num(np.asarray(scores, dtype=np.float32)), 0.0, 1.0)
    x = np.linspace(0.0, 1.0, len(_VIRIDIS), dtype=np.float32)
    out = np.stack([np.interp(s, x, _VIRIDIS[:, c]) for c in range(3)], axis=1)
    return np.round(out).astype(np.uint8)


def set_frame_time(rec: rr.RecordingStream, *, frame_index: int, log_time_ns: int) -> None:
    """Set the ``frame`` sequence and the ``time`` timeline (the recording's log time).

    Wall-clock log times become a timestamp timeline; relative clocks a duration timeline.
    """
    rec.set_time(TIMELINE_FRAME, sequence=int(frame_index))
    if int(log_time_ns) >= _EPOCH_THRESHOLD_NS:
        rec.set_time(TIMELINE_TIME, timestamp=np.datetime64(int(log_time_ns), "ns"))
    else:
        rec.set_time(TIMELINE_TIME, duration=np.timedelta64(int(log_time_ns), "ns"))


def log_annotation_context(rec: rr.RecordingStream, *, labels: Sequence[str]) -> None:
    """Log the static class table of the run: class id i = ``labels[i]`` with its colour."""
    infos = [
        rr.AnnotationInfo(id=i, label=label, color=color_of(label, i))
        for i, label in enumerate(labels)
    ]
    rec.log("world", rr.ViewCoordinates.RDF, static=True)
    rec.log("world", rr.AnnotationContext(infos), static=True)


def log_camera(
    rec: rr.RecordingStream,
    *,
    entity: str,
    intrinsics: Intrinsics,
    T_parent_camera: NDArray[np.float64] | None = None,
    static: bool = True,
) -> None:
    """Log a camera as a Pinhole (optical frame, RDF), with its pose in the parent when given."""
    if T_parent_camera is not None:
        T = np.asarray(T_parent_camera, dtype=np.float64)
        rec.log(entity, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), static=static)
    rec.log(
        entity,
        rr.Pinhole(
            image_from_camera=intrinsics.K(),
            resolution=[intrinsics.width, intrinsics.height],
            camera_xyz=rr.ViewCoordinates.RDF,
            image_plane_distance=0.15,
        ),
        static=static,
    )


def log_depth_image(rec: rr.RecordingStream, *, entity: str, depth_m: NDArray[np.float32]) -> None:
    """Log a depth image in metres (H, W) float32; 0 = invalid."""
    rec.log(
        entity,
        # small fill ratio: shown in 3D as the raw cloud, it must not hide the object points
        rr.DepthImage(
            np.asarray(depth_m, dtype=np.float32),
            meter=1.0,
            colormap="Grayscale",
            point_fill_ratio=0.3,
        ),
    )


def log_color_image(rec: rr.RecordingStream, *, entity: str, rgb: NDArray[np.uint8]) -> None:
    """Log an RGB image (H, W, 3) uint8."""
    rec.log(entity, rr.Image(np.asarray(rgb, dtype=np.uint8), color_model="RGB"))


def log_cloud(
    rec: rr.RecordingStream,
    *,
    points_cam: NDArray[np.float32],
    rgb: NDArray[np.uint8] | None = None,
    entity: str = "world/cloud",
) -> None:
    """Log the raw cloud (N, 3): grey, or its own colours (N, 3) uint8 when given."""
    colors: Any = np.asarray(rgb, dtype=np.uint8) if rgb is not None else [GREY]
    rec.log(
        entity,
        rr.Points3D(np.asarray(points_cam, dtype=np.float32), colors=colors, radii=-1.0),
    )


def log_object_points(
    rec: rr.RecordingStream,
    *,
    points_cam: NDArray[np.float32],
    affordance_ids: NDArray[np.integer],
    entity: str = "world/objects/points",
) -> None:
    """Log object points (M, 3) with ``class_ids`` = affordance id (index into the labels)."""
    rec.log(
        entity,
        rr.Points3D(
            np.asarray(points_cam, dtype=np.float32),
            class_ids=np.asarray(affordance_ids, dtype=np.uint16),
            radii=-3.0,
        ),
    )


def log_boxes(
    rec: rr.RecordingStream,
    *,
    object_ids: NDArray[np.integer],
    box_min: NDArray[np.floating],
    box_max: NDArray[np.floating],
    dominant_ids: NDArray[np.integer],
    dominant_share: NDArray[np.floating],
    labels: Sequence[str],
    entity: str = "world/objects/boxes",
) -> None:
    """Log one axis-aligned box per object (K,), labelled ``#id label share%``, coloured by label."""
    lo = np.asarray(box_min, dtype=np.float32).reshape(-1, 3)
    hi = np.asarray(box_max, dtype=np.float32).reshape(-1, 3)
    dom = np.asarray(dominant_ids, dtype=np.int64)
    text = [
        f"#{int(i)} {labels[d] if 0 <= d < len(labels) else '?'} {100.0 * float(s):.0f}%"
        for i, d, s in zip(object_ids, dom, dominant_share, strict=True)
    ]
    rec.log(
        entity,
        rr.Boxes3D(
            centers=(lo + hi) / 2.0,
            half_sizes=(hi - lo) / 2.0,
            labels=text,
            class_ids=dom.astype(np.uint16),
            show_labels=True,
        ),
    )


AXIS_COLORS = np.array([[230, 40, 40], [40, 190, 40], [40, 90, 230]], np.uint8)
"""Colours of the object frame's x, y and z arrows (Rerun's own axis colours)."""


def log_object_axes(
    rec: rr.RecordingStream,
    *,
    centroids: NDArray[np.floating],
    rotations: NDArray[np.floating],
    lengths: NDArray[np.floating],
    entity: str = "world/objects/axes",
) -> None:
    """Log the object frame of each object (K,): three arrows from its centroid (K, 3).

    ``rotations`` (K, 3, 3) are ``R_cam_object`` (columns: the frame's x, y, z in the camera
    frame), ``lengths`` (K,) the arrows' lengths in metres. K = 0 clears the previous frame's.
    """
    c = np.asarray(centroids, np.float32).reshape(-1, 3)
    R = np.asarray(rotations, np.float32).reshape(-1, 3, 3)
    length = np.asarray(lengths, np.float32).reshape(-1)
    vectors = R.transpose(0, 2, 1) * length[:, None, None]  # (K, 3 axes, 3)
    rec.log(
        entity,
        rr.Arrows3D(
            origins=np.repeat(c, 3, axis=0),
            vectors=vectors.reshape(-1, 3),
            colors=np.tile(AXIS_COLORS, (len(c), 1)),
        ),
    )


def log_scores(
    rec: rr.RecordingStream,
    *,
    points_cam: NDArray[np.float32],
    scores: NDArray[np.floating],
    labels: Sequence[str],
    root: str = "world/scores",
) -> None:
    """Log one entity per label: the object points coloured by that label's score (M, L)."""
    pts = np.asarray(points_cam, dtype=np.float32)
    sc = np.asarray(scores, dtype=np.float32).reshape(len(pts), len(labels))
    for j, label in enumerate(labels):
        rec.log(
            f"{root}/{entity_name(label)}",
            rr.Points3D(pts, colors=score_colors(sc[:, j]), radii=-3.0),
        )


def log_timings(
    rec: rr.RecordingStream, *, timings_ms: Mapping[str, float], root: str = "timings"
) -> None:
    """Log per-stage milliseconds as scalars (one time series per stage)."""
    for stage, ms in timings_ms.items():
        rec.log(f"{root}/{entity_name(stage)}", rr.Scalars(float(ms)))


def log_object_count(rec: rr.RecordingStream, *, count: int, entity: str = "stats/objects") -> None:
    """Log the number of objects found in the frame."""
    rec.log(entity, rr.Scalars(float(count)))


def object_boxes(
    *, points_cam: NDArray[np.float32], object_ids: NDArray[np.integer], ids: NDArray[np.int64]
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Return axis-aligned box min and max (K, 3) of each object id in ``ids`` (sorted)."""
    pts = np.asarray(points_cam, dtype=np.float32)
    inv = np.searchsorted(ids, np.asarray(object_ids, dtype=np.int64))
    lo = np.full((ids.size, 3), np.inf, np.float32)
    hi = np.full((ids.size, 3), -np.inf, np.float32)
    np.minimum.at(lo, inv, pts)
    np.maximum.at(hi, inv, pts)
    return lo, hi


def _eye() -> rrb.EyeControls3D:
    # Above and behind the depth camera, looking down its optical axis at what lies 1-2 m
    # ahead (y is down), over the camera's own frustum.
    return rrb.EyeControls3D(
        position=[0.0, -1.2, -0.5], look_target=[0.0, 0.0, 1.4], eye_up=[0.0, -1.0, 0.0]
    )


def make_blueprint(
    *,
    labels: Sequence[str],
    calibrated_color: bool = True,
    depth_in_3d: bool = False,
    scores: bool = True,
    timings: bool = True,
    color: bool = True,
    depth: bool = True,
) -> rrb.Blueprint:
    """Return the default layout: 3D views (affordances, one tab per label's score), images, plots.

    ``depth_in_3d``: no raw cloud was logged, so the 3D views show the depth image back-projected
    (Rerun does that for a DepthImage under a Pinhole, here in grey) as the raw cloud instead.
    ``scores`` / ``timings`` / ``color`` / ``depth``: whether score colourings, stage timings,
    colour and depth images were logged (views of missing data are left out).
    """
    hide_depth = [] if depth_in_3d else ["- world/camera/depth/image"]
    affordance_view = rrb.Spatial3DView(
        origin="world",
        name="affordances",
        contents=["+ world/**", "- world/scores/**", *hide_depth],
        eye_controls=_eye(),
    )
    score_views = [
        rrb.Spatial3DView(
            origin="world",
            name=f"score: {label}",
            contents=[
                "+ world/cloud",
                f"+ world/scores/{entity_name(label)}",
                "+ world/objects/boxes",
                "+ world/camera/**",
                *hide_depth,
            ],
            eye_controls=_eye(),
        )
        for label in (labels if scores else ())
    ]
    color_origin = "world/camera/color" if calibrated_color else "images/color"
    side: list[Any] = []
    shares: list[float] = []
    if color:
        side.append(rrb.Spatial2DView(origin=color_origin, name="colour"))
        shares.append(2)
    if depth:
        side.append(rrb.Spatial2DView(origin="world/camera/depth", name="depth"))
        shares.append(2)
    if timings:
        side.append(rrb.TimeSeriesView(origin="timings", name="milliseconds per stage"))
        shares.append(1)
    tabs = rrb.Tabs(affordance_view, *score_views, active_tab=0)
    root: Any = (
        rrb.Horizontal(tabs, rrb.Vertical(*side, row_shares=shares), column_shares=[3, 2])
        if side
        else tabs
    )
    return rrb.Blueprint(
        root,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TIMELINE_FRAME, state="collapsed"),
    )
