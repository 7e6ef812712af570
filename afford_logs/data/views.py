"""What a D435 sees of one shape: a partial view with the sensor's own errors.

:func:`sensor_partial` puts the camera where a robot's would be, renders the shape into the
depth image of the left imager (open3d ray casting, D435 intrinsics at 640x480), passes it
through the D435 error model of :mod:`afford_logs.data.sensor` (the one synthetic recordings
use: depth noise sigma = k z^2 along each pixel's ray, 1 mm quantisation, the stereo shadow
band, holes at depth discontinuities and grazing angles, random dropouts, the 0.2-6 m range),
deprojects the surviving pixels and samples 2048 of them by farthest point sampling, as
``infer`` samples a crop. Every point keeps the label of the triangle its pixel's ray hit.

Camera (:func:`robot_camera`): elevation 10-60 degrees above the object, any azimuth (objects
that face their user, :data:`~afford_logs.data.shapes.FRONT_VIEW_CATEGORIES`, within 75
degrees of their front unless ``any_side``), a roll of up to 3 degrees, and a distance drawn
uniformly from :data:`DISTANCE_M` (0.4-1.5 m), moved out to at least :data:`FIT_RADII` bounding radii for
objects too big to fit the image closer (a chair at about 1.2-1.7 m, a bed at 3.0-3.5 m).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.data.camera_path import look_at
from afford_logs.data.sensor import DEPTH_INTRINSICS_640, apply_depth_noise
from afford_logs.data.shapes import ShapeMesh, raycast_scene, view_direction
from afford_logs.types import Intrinsics

DISTANCE_M: tuple[float, float] = (0.4, 1.5)
"""Camera distance of a partial view, metres: a wrist camera near, a head camera far."""
ELEVATION_DEG: tuple[float, float] = (10.0, 60.0)
"""Camera elevation above the object's horizontal plane, degrees."""
ROLL_DEG = 3.0
"""Largest camera roll about its optical axis, degrees."""
FIT_RADII = 2.1
"""Nearest camera distance in bounding radii: the D435's 58-degree vertical field of view
holds a sphere of radius r from 1.9 r on."""
PIXELS_PER_POINT = 20
"""Pixels cast per view at most, per point kept (40,960 for 2048): a large object close up is
rendered as by a coarser D435 mode (the intrinsics scaled down by a whole factor), since only
``n`` of its points are kept."""
MIN_POINTS = 200
"""A view with fewer valid points is drawn again closer: ``infer`` drops smaller clusters."""
_TRIES = 6


def robot_camera(
    shape: ShapeMesh,
    rng: np.random.Generator,
    *,
    distance_scale: float = 1.0,
    any_side: bool = False,
) -> NDArray[np.float64]:
    """Return ``T_world_camera`` (4, 4), an optical frame looking at the shape's centre.

    See the module docstring for the ranges; ``distance_scale`` < 1 pulls the camera in (a
    retry after a view with too few points), never nearer than the fit distance. ``any_side``:
    objects that face their user are seen from every side too (see
    :func:`~afford_logs.data.shapes.view_direction`).
    """
    center, radius, direction = view_direction(
        shape, rng, elevation_deg=ELEVATION_DEG, any_side=any_side
    )
    near = max(DISTANCE_M[0], FIT_RADII * radius)
    far = max(DISTANCE_M[1], near + 0.5)
    distance = max(near, rng.uniform(near, far) * distance_scale)
    roll = np.deg2rad(rng.uniform(-ROLL_DEG, ROLL_DEG))
    return look_at(center + distance * direction, center, roll)


def _window(
    shape: ShapeMesh, T_world_cam: NDArray[np.float64], intr: Intrinsics
) -> tuple[int, int, int, int]:
    """Pixel window (u0, v0, u1, v1) holding the projection of the shape's box, plus a margin."""
    lo, hi = shape.vertices.min(axis=0), shape.vertices.max(axis=0)
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    cam = (corners - T_world_cam[:3, 3]) @ T_world_cam[:3, :3]  # (8, 3) camera frame
    z = np.maximum(cam[:, 2], 1e-3)
    u = cam[:, 0] / z * intr.fx + intr.cx
    v = cam[:, 1] / z * intr.fy + intr.cy
    m = 4
    u0 = int(np.clip(np.floor(u.min()) - m, 0, intr.width))
    u1 = int(np.clip(np.ceil(u.max()) + m + 1, 0, intr.width))
    v0 = int(np.clip(np.floor(v.min()) - m, 0, intr.height))
    v1 = int(np.clip(np.ceil(v.max()) + m + 1, 0, intr.height))
    return u0, v0, u1, v1


def render_view(
    shape: ShapeMesh,
    T_world_cam: NDArray[np.float64],
    *,
    rng: np.random.Generator,
    intrinsics: Intrinsics = DEPTH_INTRINSICS_640,
    noise: bool = True,
    max_pixels: int = PIXELS_PER_POINT * 2048,
) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """Return the shape's points a D435 at ``T_world_cam`` reports (K, 3) and their labels (K,).

    Points in the shape's frame (z up), labels class ids of the part each pixel's ray hit.
    Only the pixels of the shape's projected box are cast (the rest of the image sees nothing),
    at most ``max_pixels`` of them.
    """
    import open3d as o3d

    from afford_logs.data.sensor import scaled_intrinsics

    u0, v0, u1, v1 = _window(shape, T_world_cam, intrinsics)
    step = int(np.ceil(np.sqrt((u1 - u0) * (v1 - v0) / max_pixels)))
    if step > 1:
        w, h = -(-intrinsics.width // step), -(-intrinsics.height // step)
        intrinsics = scaled_intrinsics(intrinsics, width=w, height=h, scale=1.0 / step)
        u0, v0, u1, v1 = _window(shape, T_world_cam, intrinsics)
    if u1 <= u0 or v1 <= v0:
        return np.zeros((0, 3), np.float32), np.zeros(0, np.int64)
    u, v = np.meshgrid(np.arange(u0, u1, dtype=np.float64), np.arange(v0, v1, dtype=np.float64))
    rays_cam = np.stack(
        [(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, np.ones_like(u)],
        axis=-1,
    ).reshape(-1, 3)  # z = 1: t_hit is the z-depth
    R, eye = T_world_cam[:3, :3], T_world_cam[:3, 3]
    dirs = rays_cam @ R.T  # (P, 3) world
    rays = np.concatenate([np.broadcast_to(eye, dirs.shape), dirs], axis=1).astype(np.float32)
    hit = raycast_scene(shape).cast_rays(o3d.core.Tensor.from_numpy(rays))
    t_hit = hit["t_hit"].numpy()
    prim = hit["primitive_ids"].numpy().astype(np.int64)
    normals = hit["primitive_normals"].numpy()
    h, w = v1 - v0, u1 - u0
    clean = np.where(np.isfinite(t_hit), t_hit, 0.0).astype(np.float32).reshape(h, w)
    if noise:
        cos = np.abs((normals * dirs).sum(axis=1)) / np.linalg.norm(dirs, axis=1)
        depth = apply_depth_noise(
            clean, cos_incidence=cos.reshape(h, w).astype(np.float32), fx=intrinsics.fx, rng=rng
        )
    else:
        depth = clean
    keep = np.flatnonzero(depth.reshape(-1) > 0)
    z = depth.reshape(-1)[keep].astype(np.float64)
    points = eye + dirs[keep] * z[:, None]  # along each pixel's ray, at the reported depth
    part = shape.triangle_part[prim[keep]]
    labels = np.asarray(shape.part_affordance, np.int64)[part]
    return points.astype(np.float32), labels


def sensor_partial(
    shape: ShapeMesh, *, n: int = 2048, rng: np.random.Generator, any_side: bool = False
) -> dict[str, Any]:
    """Partial view of ``shape`` as a D435 on a robot sees it, sampled to ``n`` points.

    ``any_side``: objects that face their user (a monitor, a clock) are seen from every side,
    their backs included, instead of within 75 degrees of their front.

    Returns {"coordinate": (n, 3) float32 normalised (centroid, unit sphere), z up,
    "label": (n,) int64 class ids}; see the module docstring. A view with fewer than
    :data:`MIN_POINTS` points is drawn again nearer; ValueError if none has any.
    """
    from afford_logs.geometry.normalize import normalize_points
    from afford_logs.geometry.sample import farthest_point_sample

    points, labels = np.zeros((0, 3), np.float32), np.zeros(0, np.int64)
    for attempt in range(_TRIES):
        T = robot_camera(shape, rng, distance_scale=0.75**attempt, any_side=any_side)
        points, labels = render_view(shape, T, rng=rng, max_pixels=PIXELS_PER_POINT * n)
        if len(points) >= MIN_POINTS:
            break
    if len(points) == 0:
        raise ValueError(f"a D435 sees nothing of the {shape.category} in {_TRIES} views")
    sample = farthest_point_sample(points, n)  # as infer samples a crop (repeats when K < n)
    coord, _, _ = normalize_points(points[sample])
    return {"coordinate": coord, "label": labels[sample]}
