"""Procedural objects of the 3D AffordanceNet categories whose parts carry affordance labels.

3D AffordanceNet cannot be downloaded here, so afford-logs builds its own benchmark: every
category is assembled from open3d solids and numpy lathes, lofts and tubes with randomised
proportions, part counts and poses (a door ajar, a laptop lid angle, scissors opening), in
real-world sizes (metres), z up, resting on z = 0, centred on x = y = 0. Every part maps to
exactly one affordance class of :data:`afford_logs.labels.AFFORDANCES` or ``none``. The
table of category -> part -> label is :data:`PARTS` below (the single source; ``docs/shapes.md``
renders it with :func:`parts_table_markdown`, and a test keeps the two equal).

Parts were chosen so a model can learn them from geometry alone: the label sits on a part
with its own shape and place (a torus handle, a lip band at the top of a wall, the last
centimetres of a blade). The held-out labels (:data:`afford_logs.labels.HELD_OUT`) each occur
on several categories: ``pourable`` on the rims of mugs, bowls, vases, the mouth of bottles and
faucet spouts; ``listen`` on headphone cushions, ear buds and the speaker grilles of laptops
and monitors; ``stab`` on the tips of knives and scissors.

Samples: :func:`sample_full` draws points area-uniform over the surface that can be seen from
outside (covered faces, such as a laptop lid under its screen, are left out); :func:`sample_partial` keeps only the points a
camera at a random viewpoint sees (hidden point removal on a dense surface sample: exact ray
casting against the mesh by default, open3d's ``hidden_point_removal`` on request) and
resamples them. Both normalise the points to the unit sphere the OpenAD way
(:func:`afford_logs.geometry.normalize.normalize_points`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from afford_logs.geometry.normalize import normalize_points
from afford_logs.labels import AFFORDANCES

PARTS: dict[str, tuple[tuple[str, str], ...]] = {
    "mug": (
        ("body", "wrap_grasp"),
        ("inside", "contain"),
        ("rim", "pourable"),
        ("handle", "grasp"),
        ("base", "none"),
    ),
    "bottle": (
        ("body", "wrap_grasp"),
        ("shoulder", "none"),
        ("neck", "grasp"),
        ("mouth", "pourable"),
        ("base", "none"),
    ),
    "bowl": (
        ("outside", "wrap_grasp"),
        ("inside", "contain"),
        ("rim", "pourable"),
        ("foot", "none"),
    ),
    "vase": (
        ("body", "wrap_grasp"),
        ("neck", "none"),
        ("mouth", "pourable"),
        ("inside", "contain"),
        ("base", "none"),
    ),
    "knife": (("blade", "cut"), ("tip", "stab"), ("handle", "grasp"), ("bolster", "none")),
    "scissors": (("blade", "cut"), ("tip", "stab"), ("ring", "grasp"), ("pivot", "none")),
    "chair": (
        ("seat", "sittable"),
        ("back", "support"),
        ("armrest", "support"),
        ("leg", "move"),
        ("stretcher", "none"),
    ),
    "table": (("top", "support"), ("leg", "move"), ("apron", "none")),
    "bed": (
        ("mattress", "layable"),
        ("pillow", "layable"),
        ("frame", "support"),
        ("headboard", "none"),
        ("leg", "none"),
    ),
    "door": (("panel", "pushable"), ("handle", "pull"), ("frame", "none")),
    "faucet": (("spout", "pourable"), ("handle", "openable"), ("body", "none"), ("base", "none")),
    "laptop": (
        ("screen", "display"),
        ("lid", "none"),
        ("keyboard", "press"),
        ("touchpad", "press"),
        ("base", "none"),
        ("speaker", "listen"),
    ),
    "display": (
        ("screen", "display"),
        ("frame", "none"),
        ("stand", "none"),
        ("foot", "none"),
        ("speaker", "listen"),
    ),
    "earphone": (
        ("headband", "wear"),
        ("shell", "grasp"),
        ("cushion", "listen"),
        ("bud", "listen"),
        ("cable", "none"),
    ),
    "hat": (("crown", "wear"), ("brim", "grasp"), ("button", "none")),
    "bag": (
        ("body", "contain"),
        ("handle", "lift"),
        ("zipper", "openable"),
        ("strap", "grasp"),
    ),
    "refrigerator": (
        ("door", "openable"),
        ("handle", "pull"),
        ("inside", "contain"),
        ("cabinet", "none"),
    ),
    "microwave": (
        ("door", "openable"),
        ("button", "press"),
        ("inside", "contain"),
        ("top", "support"),
        ("cabinet", "none"),
        ("panel", "none"),
    ),
    "dishwasher": (
        ("door", "openable"),
        ("handle", "pull"),
        ("button", "press"),
        ("inside", "contain"),
        ("cabinet", "none"),
    ),
    "storage_furniture": (
        ("drawer", "openable"),
        ("door", "openable"),
        ("handle", "pull"),
        ("inside", "contain"),
        ("top", "support"),
        ("cabinet", "none"),
    ),
    "trash_can": (
        ("body", "none"),
        ("inside", "contain"),
        ("lid", "openable"),
        ("pedal", "press"),
    ),
    "keyboard": (("key", "press"), ("base", "none")),
    "clock": (("face", "display"), ("hand", "display"), ("rim", "none"), ("stand", "none")),
}
"""category -> ((part, affordance), ...): the single table of parts and their labels."""

CATEGORIES: tuple[str, ...] = tuple(PARTS)
"""The 3D AffordanceNet categories afford-logs generates (23 of 23)."""

EXTRA_PARTS: dict[str, tuple[tuple[str, str], ...]] = {
    "kettle": (
        ("body", "wrap_grasp"),
        ("spout", "pourable"),
        ("handle", "grasp"),
        ("lid", "openable"),
        ("base", "none"),
    ),
    "lamp": (("shade", "none"), ("pole", "none"), ("base", "none"), ("switch", "press")),
    "pan": (("inside", "contain"), ("outside", "none"), ("rim", "pourable"), ("handle", "grasp")),
}
"""Categories outside 3D AffordanceNet, used only in the part-segmentation source set."""

SOURCE_PARTS: dict[str, tuple[tuple[str, str], ...]] = PARTS | EXTRA_PARTS
SOURCE_CATEGORIES: tuple[str, ...] = tuple(SOURCE_PARTS)
"""The larger source set of the part-segmentation task (teacher pre-training)."""

PART_NAMES: tuple[str, ...] = tuple(
    f"{category}/{part}" for category, parts in SOURCE_PARTS.items() for part, _ in parts
)
"""Global part names ``category/part``; a global part id indexes this tuple."""

PART_OFFSET: dict[str, int] = {
    category: PART_NAMES.index(f"{category}/{parts[0][0]}")
    for category, parts in SOURCE_PARTS.items()
}
"""Global id of each category's first part: global id = PART_OFFSET[category] + part index."""

TABLETOP_CATEGORIES: tuple[str, ...] = (
    "mug",
    "bottle",
    "bowl",
    "vase",
    "knife",
    "scissors",
    "laptop",
    "display",
    "earphone",
    "hat",
    "bag",
    "keyboard",
    "clock",
    "microwave",
)
"""Categories small enough to stand on a table (used by the scene renderer)."""


@dataclass(frozen=True, eq=False)
class ShapeMesh:
    """One procedural object: a triangle mesh whose triangles belong to labelled parts.

    ``vertices`` (V, 3) metres, object frame: z up, resting on z = 0, centred on x = y = 0;
    ``triangles`` (T, 3); ``triangle_part`` (T,) index into ``part_names``; ``part_affordance``
    the class id (index into AFFORDANCES) of each part.
    """

    category: str
    vertices: NDArray[np.float64]
    triangles: NDArray[np.int32]
    triangle_part: NDArray[np.int32]
    part_names: tuple[str, ...]
    part_affordance: tuple[int, ...]

    @property
    def triangle_label(self) -> NDArray[np.int64]:
        """(T,) affordance class id of every triangle."""
        return np.asarray(self.part_affordance, dtype=np.int64)[self.triangle_part]

    @property
    def extent(self) -> NDArray[np.float64]:
        """(3,) size of the axis-aligned bounding box in metres."""
        return self.vertices.max(axis=0) - self.vertices.min(axis=0)

    def triangle_areas(self) -> NDArray[np.float64]:
        """(T,) area of every triangle in square metres."""
        v = self.vertices[self.triangles]
        return 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)


def part_affordances(category: str) -> tuple[int, ...]:
    """Return the class id of every part of ``category``, in part order."""
    return tuple(AFFORDANCES.index(label) for _, label in _parts_of(category))


def category_affordances(category: str) -> list[str]:
    """Return the affordance names (without ``none``) that occur on ``category``, in class order."""
    present = {label for _, label in _parts_of(category)} - {"none"}
    return [a for a in AFFORDANCES if a in present]


def _parts_of(category: str) -> tuple[tuple[str, str], ...]:
    try:
        return SOURCE_PARTS[category]
    except KeyError:
        raise ValueError(
            f"unknown shape category {category!r}; known: {', '.join(SOURCE_CATEGORIES)}"
        ) from None


def make_shape(category: str, rng: np.random.Generator) -> ShapeMesh:
    """Build one random object of ``category`` (deterministic for a given generator state)."""
    from afford_logs.data.categories import BUILDERS
    from afford_logs.data.primitives import PartMesh

    parts = _parts_of(category)
    mesh = PartMesh([name for name, _ in parts])
    BUILDERS[category](rng, mesh)
    vertices, triangles, triangle_part = mesh.arrays()
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    vertices = vertices - np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    return ShapeMesh(
        category=category,
        vertices=vertices,
        triangles=triangles,
        triangle_part=triangle_part,
        part_names=mesh.part_names,
        part_affordance=part_affordances(category),
    )


def sample_surface(
    shape: ShapeMesh, *, n: int, rng: np.random.Generator
) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """Draw ``n`` points area-uniform on the surface.

    Returns points (n, 3) float32 in the object frame and the triangle index (n,) of each.
    """
    areas = shape.triangle_areas()
    cdf = np.cumsum(areas)
    tri = np.searchsorted(cdf, rng.random(n) * cdf[-1], side="right")
    tri = np.minimum(tri, len(areas) - 1).astype(np.int64)
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    v = shape.vertices[shape.triangles[tri]]  # (n, 3, 3)
    w = np.stack([1.0 - s, s * (1.0 - r2), s * r2], axis=1)  # (n, 3) barycentric
    points = np.einsum("nk,nkd->nd", w, v)
    return points.astype(np.float32), tri


def _sample_dict(
    shape: ShapeMesh, points: NDArray[np.float32], tri: NDArray[np.int64]
) -> dict[str, NDArray]:
    coord, _, _ = normalize_points(points)
    part = shape.triangle_part[tri].astype(np.int64)
    label = np.asarray(shape.part_affordance, dtype=np.int64)[part]
    return {"coordinate": coord, "label": label, "part": part}


def _directions() -> NDArray[np.float64]:
    """The 26 unit directions of a 3x3x3 grid around the origin (axes, edges, corners)."""
    g = np.stack(np.meshgrid([-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0]), -1)
    d = g.reshape(-1, 3)
    d = d[np.abs(d).sum(axis=1) > 0]
    return d / np.linalg.norm(d, axis=1, keepdims=True)


EXTERIOR_DIRECTIONS: NDArray[np.float64] = _directions()
"""Directions from which :func:`exterior_mask` looks at a shape."""


def raycast_scene(shape: ShapeMesh) -> Any:
    """Return an open3d ``RaycastingScene`` holding the shape's mesh (its own frame)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        _tensor(shape.vertices.astype(np.float32)), _tensor(shape.triangles.astype(np.uint32))
    )
    return scene


def _tensor(array: NDArray) -> Any:
    import open3d as o3d

    return o3d.core.Tensor(array)  # type: ignore[call-overload]


def _first_hits(scene: Any, rays: NDArray[np.float64]) -> NDArray[np.float32]:
    """(R,) distance to the first hit of every ray (R, 6) = origin, unit direction; inf: none."""
    return np.asarray(scene.cast_rays(_tensor(rays.astype(np.float32)))["t_hit"].numpy())


def _tolerance(shape: ShapeMesh) -> float:
    # far below the thinnest part (1 mm screens, 2 mm blades): 1/2000 of the object's size
    return 5e-4 * float(shape.extent.max())


def exterior_mask(
    shape: ShapeMesh, points: NDArray[np.float32], triangle_index: NDArray[np.int64]
) -> NDArray[np.bool_]:
    """(n,) True for surface points seen from far away along some direction.

    False marks covered surface: the face of a laptop lid under its screen, the base under the
    keys, the inside of a closed cabinet. Those points carry the label of a part nobody can see
    or touch there, right next to a visible part with another label, so full-shape samples
    leave them out. A point escapes when a ray from it reaches infinity without a hit: first
    both ways along its triangle's normal (most points), then, for the rest, along the 26
    directions of :data:`EXTERIOR_DIRECTIONS`.
    """
    scene = raycast_scene(shape)
    tol = _tolerance(shape)
    p = points.astype(np.float64)

    def escapes(origins: NDArray[np.float64], dirs: NDArray[np.float64]) -> NDArray[np.bool_]:
        rays = np.concatenate([origins + tol * dirs, dirs], axis=-1).reshape(-1, 6)
        return np.isinf(_first_hits(scene, rays)).reshape(origins.shape[:-1])

    v = shape.vertices[shape.triangles[triangle_index]]  # (n, 3, 3)
    normal = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    both = np.stack([normal, -normal], axis=1)  # (n, 2, 3)
    out = np.asarray(escapes(np.repeat(p[:, None], 2, axis=1), both).any(axis=1))
    rest = np.flatnonzero(~out)
    if len(rest):
        dirs = np.broadcast_to(EXTERIOR_DIRECTIONS, (len(rest), *EXTERIOR_DIRECTIONS.shape))
        origins = np.repeat(p[rest][:, None], len(EXTERIOR_DIRECTIONS), axis=1)
        out[rest] = escapes(origins, dirs).any(axis=1)
    return out


def sample_full(
    shape: ShapeMesh, *, n: int = 2048, rng: np.random.Generator, exterior: bool = True
) -> dict[str, NDArray]:
    """Full-shape sample: ``n`` area-uniform points, normalised, with labels and part ids.

    With ``exterior`` (default) the points are area-uniform over the surface that can be seen
    from outside (:func:`exterior_mask`): an oversampled draw is filtered, then ``n`` points
    are kept. Returns {"coordinate": (n, 3) float32 in the unit sphere, "label": (n,) int64
    class ids, "part": (n,) int64 index into ``shape.part_names``}.
    """
    if not exterior:
        points, tri = sample_surface(shape, n=n, rng=rng)
        return _sample_dict(shape, points, tri)
    kept_p: list[NDArray[np.float32]] = []
    kept_t: list[NDArray[np.int64]] = []
    have, draw = 0, 2 * n
    for _ in range(4):
        points, tri = sample_surface(shape, n=draw, rng=rng)
        mask = exterior_mask(shape, points, tri)
        kept_p.append(points[mask])
        kept_t.append(tri[mask])
        have += int(mask.sum())
        if have >= n:
            break
        draw *= 2
    if have == 0:
        raise ValueError(f"no exterior surface found on the {shape.category}")
    all_p, all_t = np.concatenate(kept_p), np.concatenate(kept_t)
    pick = rng.choice(have, size=n, replace=have < n)
    return _sample_dict(shape, all_p[pick], all_t[pick])


FRONT_VIEW_CATEGORIES: tuple[str, ...] = (
    "display",
    "clock",
    "laptop",
    "refrigerator",
    "microwave",
    "dishwasher",
    "storage_furniture",
)
"""Objects that face their user or stand against a wall: ``synth dataset --sides front`` sees
only their front half (from behind, half of the views of a monitor or a clock show nothing but
``none``); ``--sides any``, the default, sees them from every side like the rest.
"""


def view_direction(
    shape: ShapeMesh,
    rng: np.random.Generator,
    *,
    elevation_deg: tuple[float, float],
    any_side: bool = False,
) -> tuple[NDArray[np.float64], float, NDArray[np.float64]]:
    """Draw the side a camera sees ``shape`` from: (centre (3,), radius, direction (3,)).

    ``centre`` is the middle of the shape's box, ``radius`` its bounding radius, ``direction``
    the unit vector from the centre towards the camera. Any azimuth, except for
    :data:`FRONT_VIEW_CATEGORIES`: within 75 degrees of their front (-y) unless ``any_side``
    (a robot that moves around a desk sees a monitor's back too); the elevation is drawn from
    ``elevation_deg``. Two draws of ``rng``, azimuth first, either way: the callers draw their
    distance after them.
    """
    center = (shape.vertices.min(axis=0) + shape.vertices.max(axis=0)) / 2
    radius = float(np.linalg.norm(shape.extent)) / 2
    if shape.category in FRONT_VIEW_CATEGORIES and not any_side:
        azimuth = -np.pi / 2 + np.deg2rad(rng.uniform(-75.0, 75.0))
    else:
        azimuth = rng.uniform(0.0, 2 * np.pi)
    elevation = np.deg2rad(rng.uniform(*elevation_deg))
    direction = np.array(
        [
            np.cos(elevation) * np.cos(azimuth),
            np.cos(elevation) * np.sin(azimuth),
            np.sin(elevation),
        ]
    )
    return center, radius, direction


def random_viewpoint(shape: ShapeMesh, rng: np.random.Generator) -> NDArray[np.float64]:
    """Return a camera position around the object, 10-60 degrees above it.

    The direction as :func:`view_direction`; the distance is 2.5-4 times the bounding
    radius, like a camera looking at an object on a table or a robot looking at furniture.
    """
    center, radius, direction = view_direction(shape, rng, elevation_deg=(10.0, 60.0))
    return center + direction * radius * rng.uniform(2.5, 4.0)


VISIBILITY_METHODS: tuple[str, ...] = ("raycast", "hpr")

HPR_RADIUS_FACTOR = 30.0
"""Spherical-flip radius of hidden point removal (``method="hpr"``), times the camera distance.

Measured against exact ray casting (``benchmarks/bench_synth.py``: two shapes per category,
8192 points, random views), precision / recall of the points HPR calls visible: factor 10
about 0.98 / 0.67 (concave regions in plain view drop out, such as the inside of a bowl), 30
0.93 / 0.79, 100 (open3d's customary value) 0.87 / 0.89. HPR cannot tell a 1 mm layer
from what it covers: at 100 half the "visible" points of a monitor are the frame under its
screen. Ray casting is the default.
"""


def visible_surface(
    shape: ShapeMesh,
    *,
    n_dense: int,
    rng: np.random.Generator,
    viewpoint: ArrayLike | None = None,
    method: str = "raycast",
) -> tuple[NDArray[np.float32], NDArray[np.int64], NDArray[np.int64]]:
    """Sample the surface densely and keep what a camera at ``viewpoint`` sees.

    Returns the dense points (n_dense, 3), their triangle indices (n_dense,) and the indices of
    the visible ones (K,). ``method="raycast"`` (default) removes hidden points exactly: a ray
    from the camera to each point (open3d RaycastingScene over the mesh) must not hit anything
    before it. ``method="hpr"`` uses open3d's ``hidden_point_removal`` (Katz et al. 2007) on the
    points alone, as one would without a mesh; it is about 3x slower and approximate (see
    :data:`HPR_RADIUS_FACTOR`).
    """
    import open3d as o3d

    if method not in VISIBILITY_METHODS:
        raise ValueError(f"unknown visibility method {method!r}: use {VISIBILITY_METHODS}")
    eye = random_viewpoint(shape, rng) if viewpoint is None else np.asarray(viewpoint, float)
    points, tri = sample_surface(shape, n=n_dense, rng=rng)
    if method == "hpr":
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points.astype(np.float64)))
        distance = float(np.linalg.norm(points.mean(axis=0) - eye))
        _, visible = cloud.hidden_point_removal(eye, distance * HPR_RADIUS_FACTOR)
        return points, tri, np.sort(np.asarray(visible, dtype=np.int64))
    scene = raycast_scene(shape)
    ray = points.astype(np.float64) - eye  # (n, 3)
    dist = np.linalg.norm(ray, axis=1)
    rays = np.concatenate([np.broadcast_to(eye, ray.shape), ray / dist[:, None]], axis=1)
    t_hit = _first_hits(scene, rays)
    # visible when the first hit is the point itself (up to float32 and the tolerance)
    return points, tri, np.flatnonzero(t_hit >= dist - _tolerance(shape)).astype(np.int64)


def sample_partial(
    shape: ShapeMesh,
    *,
    n: int = 2048,
    rng: np.random.Generator,
    viewpoint: ArrayLike | None = None,
    dense: int | None = None,
    method: str = "raycast",
) -> dict[str, NDArray]:
    """Partial-view sample: the points visible from a (random) viewpoint, resampled to ``n``.

    A dense surface sample (``dense``, default 4 n) goes through hidden point removal
    (:func:`visible_surface`, ``method``); the visible points are drawn without replacement
    when there are at least ``n`` of them, with replacement otherwise, then normalised by
    their own centroid and radius (as a crop from a real depth camera would be). Same dict as
    :func:`sample_full`.
    """
    points, tri, visible = visible_surface(
        shape, n_dense=dense or 4 * n, rng=rng, viewpoint=viewpoint, method=method
    )
    if len(visible) == 0:
        raise ValueError(f"nothing of the {shape.category} is visible from {viewpoint!r}")
    pick = rng.choice(len(visible), size=n, replace=len(visible) < n)
    keep = visible[pick]
    return _sample_dict(shape, points[keep], tri[keep])


def parts_table_markdown() -> str:
    """Render :data:`PARTS` as the markdown table of ``docs/shapes.md``."""
    rows = ["| category | part | affordance |", "|---|---|---|"]
    for category, parts in PARTS.items():
        for i, (part, label) in enumerate(parts):
            rows.append(f"| {category if i == 0 else ''} | {part} | {label} |")
    return "\n".join(rows) + "\n"
