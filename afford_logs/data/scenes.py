"""Synthetic RealSense recordings: a tabletop scene rendered by ray casting, with ground truth.

A scene is a room (floor, four walls), a table (top and legs) and K shapes from
:mod:`afford_logs.data.shapes` standing on the table top without overlap. A camera moves on a
smooth arc around the objects, 0.6-1.4 m away and looking down at them, like a wrist or head
camera of a robot. Each frame is rendered with open3d's :class:`RaycastingScene` as a D435 would
see it: z-depth of the left imager in metres (D435-like intrinsics), the colour image of the RGB
camera through realistic depth-to-colour extrinsics, and per-pixel ground truth (object id 1..K,
0 for table/floor/walls, and the affordance class id of the hit part).

Noise (``SceneConfig.noise``) is the stereo sensor's, and ``SceneConfig.accelerometer`` adds a
D435i's accelerometer reading to each frame, see :mod:`afford_logs.data.sensor`; the
camera path and clock are in :mod:`afford_logs.data.camera_path`, the colour shading in
:mod:`afford_logs.data.shading`.

World frame: z up, the table top centred on x = y = 0. Camera frames are optical (x right,
y down, z forward).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.data.camera_path import FPS, device_stamps, sample_arc
from afford_logs.data.placement import box_mesh, footprint, rects_overlap
from afford_logs.data.primitives import rot_z
from afford_logs.data.sensor import (
    COLOR_INTRINSICS_640,
    DEPTH_INTRINSICS_640,
    MAX_RANGE_M,
    MIN_RANGE_M,
    NOISE_K_PER_M,
    STEREO_BASELINE_M,
    accelerometer_reading,
    apply_depth_noise,
    color_depth_extrinsics,
    scaled_intrinsics,
)
from afford_logs.data.shading import (
    FLOOR,
    MATERIAL_RGB,
    METAL,
    OBJECT,
    SKY_RGB,
    WALL,
    WOOD,
    part_colors,
    shade,
    upsample2,
)
from afford_logs.data.shapes import CATEGORIES, TABLETOP_CATEGORIES, ShapeMesh, make_shape
from afford_logs.errors import ConfigError, OutputError
from afford_logs.io.layouts import WRITABLE_LAYOUTS, Layout
from afford_logs.labels import NONE_ID
from afford_logs.types import DepthFrame, GroundTruth, Intrinsics

__all__ = [
    "COLOR_INTRINSICS_640", "DEPTH_INTRINSICS_640", "MAX_RANGE_M", "MIN_RANGE_M",
    "NOISE_K_PER_M", "STEREO_BASELINE_M", "PlacedObject", "RenderedFrame", "Scene",
    "SceneConfig", "build_scene", "render_frames", "synth_recording",
]  # fmt: skip

DEPTH_FRAME_ID = "camera_depth_optical_frame"
COLOR_FRAME_ID = "camera_color_optical_frame"
DEPTH_TOPIC = "/camera/depth/image_rect_raw"

FLOOR_SIZE_M = 12.0
WALL_HEIGHT_M = 2.6
PLACEMENT_MARGIN_M = 0.06  # free space between object footprints (keeps clusters apart)
MAX_SIDE = 4096  # pixels; a RealSense streams at most 1920x1080


@dataclass(frozen=True)
class SceneConfig:
    """Everything that decides a synthetic recording; the same config renders the same frames."""

    frames: int = 30
    objects: int = 3
    seed: int = 0
    width: int = 640
    height: int = 480
    noise: bool = True
    categories: tuple[str, ...] = TABLETOP_CATEGORIES
    accelerometer: bool = True


@dataclass(frozen=True, eq=False)
class PlacedObject:
    """One shape of the scene: ``T_world_object`` (4, 4) puts its z = 0 base on the table top."""

    object_id: int
    shape: ShapeMesh
    T_world_object: NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class RenderedFrame:
    """A rendered frame plus what only a renderer knows.

    ``depth_clean_m`` (H, W) float32 noise-free z-depth (0 where nothing is hit in range);
    ``T_world_depth`` (4, 4) pose of the depth optical frame in the world.
    """

    frame: DepthFrame
    depth_clean_m: NDArray[np.float32]
    T_world_depth: NDArray[np.float64]


def _pixel_rays(intr: Intrinsics) -> NDArray[np.float32]:
    """Return (H*W, 3) ray directions through pixel centres with z = 1 (so t_hit = z-depth)."""
    u, v = np.meshgrid(
        np.arange(intr.width, dtype=np.float64), np.arange(intr.height, dtype=np.float64)
    )
    dirs = np.stack(
        [(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], axis=-1
    ).reshape(-1, 3)
    return dirs.astype(np.float32)


class Scene:
    """A built tabletop scene: meshes, a ray-casting scene, a camera trajectory, a renderer.

    Build with :func:`build_scene`; :meth:`render` gives frame ``i`` (deterministic per config).
    """

    def __init__(self, cfg: SceneConfig) -> None:
        import open3d as o3d

        _check_config(cfg)
        self.cfg = cfg
        rng = np.random.default_rng([cfg.seed, 0x5CE7E])
        self.depth_intrinsics = scaled_intrinsics(
            DEPTH_INTRINSICS_640, width=cfg.width, height=cfg.height
        )
        self.color_intrinsics = scaled_intrinsics(
            COLOR_INTRINSICS_640, width=cfg.width, height=cfg.height
        )
        self.T_color_depth = color_depth_extrinsics()
        self._T_depth_color = np.linalg.inv(self.T_color_depth)

        replace = cfg.objects > len(cfg.categories)
        categories = rng.choice(np.array(cfg.categories), size=cfg.objects, replace=replace)
        shapes = [make_shape(str(c), rng) for c in categories]
        self.table_size, self.table_height = self._make_table(rng, shapes)
        self.objects = self._place_objects(rng, shapes)

        # One ray-casting scene with every mesh; per geometry id: object id, material, and the
        # offset of its triangles in the flat per-triangle affordance / colour tables.
        self._raycaster = o3d.t.geometry.RaycastingScene()
        gid_object: list[int] = []
        gid_material: list[int] = []
        tri_aff: list[NDArray[np.uint8]] = []
        tri_rgb: list[NDArray[np.float32]] = []
        for vertices, triangles, material in self._background_meshes(rng):
            self._add_mesh(vertices, triangles)
            gid_object.append(0)
            gid_material.append(material)
            tri_aff.append(np.full(len(triangles), NONE_ID, np.uint8))
            tri_rgb.append(np.tile(MATERIAL_RGB[material], (len(triangles), 1)))
        for obj in self.objects:
            v = obj.shape.vertices @ obj.T_world_object[:3, :3].T + obj.T_world_object[:3, 3]
            self._add_mesh(v, obj.shape.triangles)
            gid_object.append(obj.object_id)
            gid_material.append(OBJECT)
            part_aff = np.asarray(obj.shape.part_affordance, np.uint8)
            tri_aff.append(part_aff[obj.shape.triangle_part])
            tri_rgb.append(part_colors(len(obj.shape.part_names), rng)[obj.shape.triangle_part])
        # Index len(gids) stands for "no hit": background, none, one extra table entry.
        self._gid_object = np.array(gid_object + [0], np.uint16)
        self._gid_material = np.array(gid_material + [-1], np.int64)
        self._gid_offset = np.cumsum([0] + [len(a) for a in tri_aff]).astype(np.int64)
        self._tri_aff = np.concatenate(tri_aff + [np.array([NONE_ID], np.uint8)])
        self._tri_rgb = np.concatenate(tri_rgb + [SKY_RGB])

        self._depth_inv_norm = 1.0 / np.linalg.norm(_pixel_rays(self.depth_intrinsics), axis=1)
        ci = self.color_intrinsics
        self._color_half = scaled_intrinsics(
            ci, width=(ci.width + 1) // 2, height=(ci.height + 1) // 2, scale=0.5
        )
        self._color_inv_norm = 1.0 / np.linalg.norm(_pixel_rays(self._color_half), axis=1)
        self.poses = self._make_trajectory(rng)  # (F, 4, 4) T_world_depth
        self._stamps_ns = device_stamps(rng, frames=cfg.frames)

    # scene content -----------------------------------------------------------------------

    def _add_mesh(self, vertices: NDArray[np.float64], triangles: NDArray[np.int32]) -> None:
        import open3d as o3d

        self._raycaster.add_triangles(
            o3d.core.Tensor.from_numpy(np.ascontiguousarray(vertices, np.float32)),
            o3d.core.Tensor.from_numpy(np.ascontiguousarray(triangles, np.uint32)),
        )

    def _make_table(
        self, rng: np.random.Generator, shapes: list[ShapeMesh]
    ) -> tuple[tuple[float, float], float]:
        """Pick a table that holds ``shapes`` with room to spare (at least 2.5x their area)."""
        size = np.array([rng.uniform(1.0, 1.5), rng.uniform(0.7, 0.9)])
        dims = np.array([s.extent[:2] for s in shapes]) + PLACEMENT_MARGIN_M  # (K, 2)
        need = 2.5 * float(np.prod(dims, axis=1).sum())
        size *= max(1.0, np.sqrt(need / float(np.prod(size))), (dims.max() + 0.15) / size.min())
        return (float(size[0]), float(size[1])), float(rng.uniform(0.70, 0.78))

    def _place_objects(
        self, rng: np.random.Generator, shapes: list[ShapeMesh]
    ) -> tuple[PlacedObject, ...]:
        """Put the shapes on the table top, largest first, each as close to the others as fits.

        Footprints are the rotated xy bounding rectangles, kept PLACEMENT_MARGIN_M apart.
        """
        half = np.array(self.table_size) / 2 - 0.03
        order = np.argsort([-np.prod(s.extent[:2]) for s in shapes], kind="stable")
        poses: dict[int, NDArray[np.float64]] = {}
        rects: list[NDArray[np.float64]] = []
        for k in order:
            shape = shapes[k]
            anchor = np.mean([r.mean(axis=0) for r in rects], axis=0) if rects else np.zeros(2)
            best: tuple[float, float, NDArray[np.float64], NDArray[np.float64]] | None = None
            for _ in range(256):
                yaw = rng.uniform(-np.pi, np.pi)
                xy = rng.uniform(-1, 1, 2) * half
                rect = footprint(shape, yaw, xy)
                if np.any(np.abs(rect) > half):
                    continue
                if any(rects_overlap(rect, other, PLACEMENT_MARGIN_M) for other in rects):
                    continue
                dist = float(np.linalg.norm(xy - anchor))
                if best is None or dist < best[0]:
                    best = (dist, yaw, xy, rect)
                if not rects:
                    # The first (largest) object goes anywhere it fits: pulled to the centre it
                    # can leave no side wide enough for the next one.
                    break
            if best is None:
                raise ConfigError(
                    f"cannot place {len(shapes)} objects on the table without overlap "
                    f"(placed {len(rects)}): ask for fewer objects"
                )
            _, yaw, xy, rect = best
            T = np.eye(4)
            T[:3, :3] = rot_z(yaw)
            T[:3, 3] = (xy[0], xy[1], self.table_height)
            poses[int(k)] = T
            rects.append(rect)
        return tuple(
            PlacedObject(object_id=k + 1, shape=shape, T_world_object=poses[k])
            for k, shape in enumerate(shapes)
        )

    def _background_meshes(
        self, rng: np.random.Generator
    ) -> Iterator[tuple[NDArray[np.float64], NDArray[np.int32], int]]:
        (sx, sy), h = self.table_size, self.table_height
        top = 0.03
        yield (*box_mesh((sx, sy, top), (0.0, 0.0, h - top / 2)), WOOD)
        leg = 0.05
        lx, ly = sx / 2 - 0.06, sy / 2 - 0.06
        for ix, iy in ((-1, -1), (-1, 1), (1, -1), (1, 1)):
            yield (*box_mesh((leg, leg, h - top), (ix * lx, iy * ly, (h - top) / 2)), METAL)
        # Room: the table stands somewhere in a 4-6 m room, at least 1.9 m from each wall.
        room = rng.uniform(4.0, 6.0, 2)
        centre = rng.uniform(-1, 1, 2) * (room / 2 - 1.9)
        yield (*box_mesh((FLOOR_SIZE_M, FLOOR_SIZE_M, 0.02), (centre[0], centre[1], -0.01)), FLOOR)
        t = 0.05
        for axis in (0, 1):
            for side in (-1, 1):
                c = [centre[0], centre[1], WALL_HEIGHT_M / 2]
                c[axis] += side * (room[axis] / 2 + t / 2)
                size = [room[0] + 2 * t, room[1] + 2 * t, WALL_HEIGHT_M]
                size[axis] = t
                yield (*box_mesh((size[0], size[1], size[2]), (c[0], c[1], c[2])), WALL)

    # camera ------------------------------------------------------------------------------

    def _make_trajectory(self, rng: np.random.Generator) -> NDArray[np.float64]:
        """Pick a smooth arc on which frame 0 sees every object; (F, 4, 4) T_world_depth."""
        centers = np.array([o.T_world_object[:3, 3] for o in self.objects])
        target = np.array([*centers[:, :2].mean(axis=0), self.table_height + 0.06])
        best: tuple[float, NDArray[np.float64]] | None = None
        for _ in range(40):
            poses = sample_arc(rng, target=target, frames=self.cfg.frames)
            score = self._visibility_score(poses)
            if best is None or score > best[0]:
                best = (score, poses)
            if score >= 1.0:
                break
        assert best is not None
        return best[1]

    def _visibility_score(self, poses: NDArray[np.float64]) -> float:
        """1.0 when every object fills >= 0.1 % of frame 0 and no camera is in the geometry."""
        import open3d as o3d

        eyes = poses[:, :3, 3].astype(np.float32)
        if (
            float(self._raycaster.compute_distance(o3d.core.Tensor.from_numpy(eyes)).numpy().min())
            < 0.25
        ):
            return -1.0
        small = scaled_intrinsics(
            self.depth_intrinsics, width=self.cfg.width // 4, height=self.cfg.height // 4
        )
        _, gid, _, _, _ = self._cast(poses[0], small)
        counts = np.bincount(self._gid_object[gid], minlength=len(self.objects) + 1)
        frac = counts[1:] / (small.width * small.height)
        return float(min(1.0, frac.min() / 0.001))

    # rendering ---------------------------------------------------------------------------

    def _cast(
        self, T_world_cam: NDArray[np.float64], intr: Intrinsics
    ) -> tuple[
        NDArray[np.float32],
        NDArray[np.uint32],
        NDArray[np.uint32],
        NDArray[np.float32],
        NDArray[np.float32],
    ]:
        """Cast one ray per pixel; return t_hit, geometry, triangle, normal, ray direction.

        Directions (N, 3) are in the world frame with z = 1 in the camera frame, so ``t_hit``
        is the z-depth; normals are in the world frame. A miss gets the background geometry
        index ``len(self._gid_object) - 1`` and triangle 0, so lookups need no masking.
        """
        import open3d as o3d

        # open3d puts pixel centres at u + 0.5; ROS / RealSense intrinsics at u.
        K = intr.K()
        K[0, 2] += 0.5
        K[1, 2] += 0.5
        rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
            o3d.core.Tensor.from_numpy(K),
            o3d.core.Tensor.from_numpy(np.linalg.inv(T_world_cam)),
            intr.width,
            intr.height,
        )
        hit = self._raycaster.cast_rays(rays)
        gid = hit["geometry_ids"].numpy().reshape(-1)  # uint32
        miss = gid == o3d.t.geometry.RaycastingScene.INVALID_ID
        gid[miss] = len(self._gid_object) - 1
        prim = hit["primitive_ids"].numpy().reshape(-1)
        prim[miss] = 0
        normals = hit["primitive_normals"].numpy().reshape(-1, 3)
        dirs = rays.numpy().reshape(-1, 6)[:, 3:]
        return hit["t_hit"].numpy().reshape(-1), gid, prim, normals, dirs

    def set_poses(self, poses: NDArray[np.float64]) -> None:
        """Replace the camera path by ``poses`` (frames, 4, 4) T_world_depth (scan views)."""
        self.poses = np.asarray(poses, np.float64).reshape(self.cfg.frames, 4, 4).copy()

    def render(self, index: int, *, color: bool = True) -> RenderedFrame:
        """Render frame ``index``: depth, colour (unless not ``color``), ground truth, accel."""
        cfg, intr = self.cfg, self.depth_intrinsics
        if not 0 <= index < cfg.frames:
            raise IndexError(f"frame {index} out of range 0..{cfg.frames - 1}")
        T_world_depth = self.poses[index]
        t_hit, gid, prim, normals, dirs = self._cast(T_world_depth, intr)
        in_range = (t_hit >= MIN_RANGE_M) & (t_hit <= MAX_RANGE_M)
        clean = np.where(in_range, t_hit, np.float32(0)).reshape(intr.height, intr.width)
        if cfg.noise:
            rng = np.random.default_rng([cfg.seed, 0xF7A3E, index])
            cos_incidence = np.abs(np.einsum("ij,ij->i", normals, dirs)) * self._depth_inv_norm
            depth = apply_depth_noise(
                clean, cos_incidence=cos_incidence.reshape(clean.shape), fx=intr.fx, rng=rng
            )
        else:
            depth = clean.copy()
        valid = depth.ravel() > 0
        object_ids = np.where(valid, self._gid_object[gid], np.uint16(0))
        affordance_ids = np.where(
            valid, self._tri_aff[self._gid_offset[gid] + prim], np.uint8(NONE_ID)
        )
        rgb = self._render_color(T_world_depth @ self._T_depth_color, index) if color else None
        accel = (
            accelerometer_reading(T_world_depth[:3, :3], seed=(cfg.seed, index), noise=cfg.noise)
            if cfg.accelerometer
            else None
        )
        frame = DepthFrame(
            index=index,
            topic=DEPTH_TOPIC,
            frame_id=DEPTH_FRAME_ID,
            stamp_ns=int(self._stamps_ns[index]),
            log_time_ns=round(index * 1e9 / FPS),
            depth_m=depth,
            intrinsics=intr,
            depth_scale=0.001,
            color=rgb,
            color_intrinsics=self.color_intrinsics if color else None,
            color_frame_id=COLOR_FRAME_ID if color else None,
            T_color_depth=self.T_color_depth.copy() if color else None,
            accel_mps2=accel,
            ground_truth=GroundTruth(
                object_ids=object_ids.reshape(intr.height, intr.width),
                affordance_ids=affordance_ids.reshape(intr.height, intr.width),
            ),
        )
        return RenderedFrame(frame=frame, depth_clean_m=clean, T_world_depth=T_world_depth.copy())

    def _render_color(self, T_world_color: NDArray[np.float64], index: int) -> NDArray[np.uint8]:
        """Shade the colour camera's view (:mod:`afford_logs.data.shading`), at half resolution."""
        ci = self.color_intrinsics
        half = self._color_half
        t_hit, gid, prim, n, dirs = self._cast(T_world_color, half)
        rgb = shade(
            self._tri_rgb[self._gid_offset[gid] + prim],  # (N, 3)
            material=self._gid_material[gid],
            t_hit=t_hit,
            dirs=dirs,
            normals=n,
            eye=T_world_color[:3, 3].astype(np.float32),
            inv_norm=self._color_inv_norm,
        )
        rgb = upsample2(rgb.reshape(half.height, half.width, 3))[: ci.height, : ci.width]
        if self.cfg.noise:
            rng = np.random.default_rng([self.cfg.seed, 0xC0102, index])
            rgb += rng.integers(-3, 4, rgb.shape, dtype=np.int8)
        return np.clip(rgb, 0, 255).astype(np.uint8)

    # checks for tests and tools ---------------------------------------------------------

    def hit_points_world(self, index: int) -> NDArray[np.float32]:
        """Return the ray-cast hit point (H*W, 3) of every depth pixel of frame ``index``.

        World frame, row-major pixel order, NaN where no surface is hit within range.
        """
        T = self.poses[index]
        t_hit, _, _, _, dirs = self._cast(T, self.depth_intrinsics)
        points = T[:3, 3].astype(np.float32) + dirs * t_hit[:, None]
        points[~((t_hit >= MIN_RANGE_M) & (t_hit <= MAX_RANGE_M))] = np.nan
        return points

    def color_object_ids(self, index: int) -> NDArray[np.uint16]:
        """Return the object id (H, W) the colour camera sees at each pixel of frame ``index``."""
        ci = self.color_intrinsics
        _, gid, _, _, _ = self._cast(self.poses[index] @ self._T_depth_color, ci)
        return self._gid_object[gid].reshape(ci.height, ci.width)

    def surface_distance(self, points_world: NDArray[np.float32]) -> NDArray[np.float32]:
        """Return the distance (N,) of world points to the nearest surface of the scene."""
        import open3d as o3d

        pts = o3d.core.Tensor.from_numpy(np.ascontiguousarray(points_world, np.float32))
        return self._raycaster.compute_distance(pts).numpy()  # type: ignore[no-any-return]

    def summary(self) -> dict[str, Any]:
        """Return a JSON-able description: objects (id, category, position), table, frames."""
        return {
            "frames": self.cfg.frames,
            "seed": self.cfg.seed,
            "noise": self.cfg.noise,
            "resolution": [self.cfg.width, self.cfg.height],
            "table": {"size_m": list(self.table_size), "height_m": self.table_height},
            "objects": [
                {
                    "id": o.object_id,
                    "category": o.shape.category,
                    "position_m": [round(float(c), 4) for c in o.T_world_object[:3, 3]],
                }
                for o in self.objects
            ],
        }


def _check_config(cfg: SceneConfig) -> None:
    if cfg.frames < 1:
        raise ConfigError(f"frames must be at least 1, got {cfg.frames}")
    if not 1 <= cfg.objects <= 12:
        raise ConfigError(f"objects must be between 1 and 12, got {cfg.objects}")
    if cfg.width < 64 or cfg.height < 48:
        raise ConfigError(f"resolution {cfg.width}x{cfg.height} too small: use at least 64x48")
    if cfg.width > MAX_SIDE or cfg.height > MAX_SIDE:
        raise ConfigError(
            f"resolution {cfg.width}x{cfg.height} too large: at most {MAX_SIDE} pixels a side"
        )
    if not 0 <= cfg.seed < 2**63:
        raise ConfigError(f"seed must be between 0 and 2**63 - 1, got {cfg.seed}")
    if not cfg.categories:
        raise ConfigError("no categories given: pass at least one shape category")
    unknown = sorted(set(cfg.categories) - set(CATEGORIES))
    if unknown:
        raise ConfigError(
            f"unknown shape categories {unknown}: choose from {', '.join(CATEGORIES)}"
        )


def build_scene(cfg: SceneConfig) -> Scene:
    """Build the scene of ``cfg``: table, placed objects, room, camera trajectory."""
    return Scene(cfg)


def render_frames(cfg: SceneConfig) -> Iterator[DepthFrame]:
    """Yield the ``cfg.frames`` depth frames of the scene of ``cfg`` (with colour and ground truth)."""
    scene = build_scene(cfg)
    for i in range(cfg.frames):
        yield scene.render(i).frame


class _FrameStream:
    """The frames of a scene as a sized iterable (progress bars know the total), timed."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.render_s = 0.0

    def __len__(self) -> int:
        return self.scene.cfg.frames

    def __iter__(self) -> Iterator[DepthFrame]:
        for i in range(self.scene.cfg.frames):
            t0 = time.perf_counter()
            frame = self.scene.render(i).frame
            self.render_s += time.perf_counter() - t0
            yield frame


def synth_recording(
    out: str | Path,
    *,
    layout: Layout | str,
    frames: int,
    objects: int,
    seed: int,
    noise: bool = True,
    progress: bool = True,
    width: int = 640,
    height: int = 480,
    force: bool = False,
    accelerometer: bool = True,
) -> dict[str, Any]:
    """Render a synthetic tabletop recording and write it in a RealSense ``layout``.

    The container follows ``out``'s extension where the layout allows several (see
    :func:`afford_logs.io.writers.write_recording`); ground truth goes on its ``afford_gt``
    topics, the ``accelerometer`` on the layout's own. Returns a JSON-able summary: path,
    layout, frames, objects (id, category, position), table, seconds, ms of rendering per frame.

    Raises:
        ConfigError: bad scene parameters or layout. OutputError: an extension the layout
        cannot be written to, or ``out`` exists and ``force`` is not set.
    """
    from afford_logs.io.writers import write_recording

    if layout not in WRITABLE_LAYOUTS:
        choices = ", ".join(WRITABLE_LAYOUTS)
        raise ConfigError(f"unknown layout {layout!r}: choose one of {choices}")
    out = Path(out)
    if (out.exists() or out.is_symlink()) and not force:
        raise OutputError(f"{out} exists: pass --force to overwrite it or choose another name")
    cfg = SceneConfig(
        frames=frames, objects=objects, seed=seed, width=width, height=height, noise=noise,
        accelerometer=accelerometer,
    )  # fmt: skip
    t_start = time.perf_counter()
    stream = _FrameStream(build_scene(cfg))
    write_recording(out, layout=layout, frames=stream, progress=progress, force=force)
    summary = stream.scene.summary()
    summary.update(
        path=str(out),
        layout=layout,
        seconds=round(time.perf_counter() - t_start, 3),
        render_ms_per_frame=round(1000.0 * stream.render_s / cfg.frames, 2),
    )
    return summary
