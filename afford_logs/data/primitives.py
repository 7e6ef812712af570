"""Mesh primitives for the procedural shapes: open3d solids plus numpy lofts, lathes and tubes.

Every function returns ``(vertices (V, 3) float64, triangles (T, 3) int32)`` in metres, or a
third array with a per-triangle tag where a primitive has faces of different meaning (the
segments of a lathe profile, the inside and outside of an open box). :class:`PartMesh`
collects the pieces of one object together with the part each triangle belongs to.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

Mesh = tuple[NDArray[np.float64], NDArray[np.int32]]
ORIGIN = (0.0, 0.0, 0.0)


# ---------------------------------------------------------------- transforms


def rot_x(angle: float) -> NDArray[np.float64]:
    """Return the rotation matrix about x by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> NDArray[np.float64]:
    """Return the rotation matrix about y by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> NDArray[np.float64]:
    """Return the rotation matrix about z by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


_AXIS_FROM_Z = {
    "x": rot_y(np.pi / 2),
    "y": rot_x(-np.pi / 2),
    "z": np.eye(3),
}


def transform(
    vertices: NDArray[np.float64],
    *,
    R: ArrayLike | None = None,
    t: ArrayLike | None = None,
    pivot: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Return ``R @ (v - pivot) + pivot + t`` for every vertex (pivot defaults to the origin)."""
    out = np.asarray(vertices, dtype=np.float64)
    if R is not None:
        p = np.zeros(3) if pivot is None else np.asarray(pivot, dtype=np.float64)
        out = (out - p) @ np.asarray(R, dtype=np.float64).T + p
    if t is not None:
        out = out + np.asarray(t, dtype=np.float64)
    return out


def _o3d_arrays(mesh: object) -> Mesh:
    v = np.asarray(mesh.vertices, dtype=np.float64)  # type: ignore[attr-defined]
    t = np.asarray(mesh.triangles, dtype=np.int32)  # type: ignore[attr-defined]
    return v, t


# ---------------------------------------------------------------- open3d solids


def box(size: ArrayLike, center: ArrayLike = ORIGIN) -> Mesh:
    """Return an axis-aligned box of ``size`` (sx, sy, sz) centred on ``center``."""
    import open3d as o3d

    s = np.asarray(size, dtype=np.float64)
    v, t = _o3d_arrays(o3d.geometry.TriangleMesh.create_box(s[0], s[1], s[2]))
    return v - s / 2 + np.asarray(center, dtype=np.float64), t


def _revolved(
    create: Callable[..., object],
    radius: float,
    height: float,
    *,
    at: ArrayLike,
    axis: str,
    resolution: int,
) -> Mesh:
    """An open3d solid of revolution (``create`` builds it along z) turned to ``axis``, then
    moved by ``at``."""
    v, t = _o3d_arrays(create(radius, height, resolution=resolution, split=1))
    return transform(v, R=_AXIS_FROM_Z[axis], t=at), t


def cylinder(
    radius: float,
    height: float,
    center: ArrayLike = ORIGIN,
    *,
    axis: str = "z",
    resolution: int = 24,
) -> Mesh:
    """Return a closed cylinder along ``axis`` ("x", "y" or "z") centred on ``center``."""
    import open3d as o3d

    create = o3d.geometry.TriangleMesh.create_cylinder
    return _revolved(create, radius, height, at=center, axis=axis, resolution=resolution)


def cone(
    radius: float,
    height: float,
    base_center: ArrayLike = ORIGIN,
    *,
    axis: str = "z",
    resolution: int = 24,
) -> Mesh:
    """Return a cone whose base disc is centred on ``base_center``, apex along ``axis``."""
    import open3d as o3d

    create = o3d.geometry.TriangleMesh.create_cone
    return _revolved(create, radius, height, at=base_center, axis=axis, resolution=resolution)


def torus(
    ring_radius: float,
    tube_radius: float,
    center: ArrayLike = ORIGIN,
    *,
    axis: str = "z",
    scale: ArrayLike = (1.0, 1.0, 1.0),
    resolution: int = 32,
) -> Mesh:
    """Return a torus around ``axis``; ``scale`` stretches it (an elliptic ring) before placing."""
    import open3d as o3d

    v, t = _o3d_arrays(
        o3d.geometry.TriangleMesh.create_torus(
            ring_radius, tube_radius, radial_resolution=resolution, tubular_resolution=10
        )
    )
    v = v * np.asarray(scale, dtype=np.float64)
    return transform(v, R=_AXIS_FROM_Z[axis], t=center), t


def ellipsoid(radii: ArrayLike, center: ArrayLike = ORIGIN, *, resolution: int = 12) -> Mesh:
    """Return an ellipsoid with semi-axes ``radii`` centred on ``center``."""
    import open3d as o3d

    v, t = _o3d_arrays(o3d.geometry.TriangleMesh.create_sphere(1.0, resolution=resolution))
    return v * np.asarray(radii, dtype=np.float64) + np.asarray(center, dtype=np.float64), t


# ---------------------------------------------------------------- numpy lofts


def loft(
    rings: NDArray[np.float64], *, caps: bool = False
) -> tuple[NDArray[np.float64], NDArray[np.int32], NDArray[np.int32]]:
    """Connect consecutive closed rings (K, M, 3) with quads.

    Returns vertices, triangles and, per triangle, the index k of the band between ring k and
    ring k + 1 (caps get -1 for the first ring and K - 1 for the last).
    """
    K, M, _ = rings.shape
    verts = rings.reshape(-1, 3)
    k = np.arange(K - 1)[:, None]
    j = np.arange(M)[None, :]
    a = k * M + j
    b = k * M + (j + 1) % M
    c = (k + 1) * M + (j + 1) % M
    d = (k + 1) * M + j
    tris = np.concatenate(
        [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]
    )
    band = np.concatenate([np.repeat(np.arange(K - 1), M)] * 2)
    if caps:
        centers = np.stack([rings[0].mean(0), rings[-1].mean(0)])
        c0, c1 = len(verts), len(verts) + 1
        verts = np.concatenate([verts, centers])
        jj = np.arange(M)
        cap0 = np.stack([np.full(M, c0), (jj + 1) % M, jj], -1)
        cap1 = np.stack([np.full(M, c1), (K - 1) * M + jj, (K - 1) * M + (jj + 1) % M], -1)
        tris = np.concatenate([tris, cap0, cap1])
        band = np.concatenate([band, np.full(M, -1), np.full(M, K - 1)])
    return verts, tris.astype(np.int32), band.astype(np.int32)


def lathe(
    profile_rz: ArrayLike,
    *,
    resolution: int = 32,
    center: ArrayLike = ORIGIN,
    scale_xy: ArrayLike = (1.0, 1.0),
) -> tuple[NDArray[np.float64], NDArray[np.int32], NDArray[np.int32]]:
    """Revolve a (P, 2) profile of (radius, z) points about the z axis.

    Returns vertices, triangles and per triangle the profile segment it comes from, so that
    callers can map segments to parts. Profiles that start or end on the axis (r = 0) close.
    """
    prof = np.asarray(profile_rz, dtype=np.float64)
    theta = np.linspace(0.0, 2 * np.pi, resolution, endpoint=False)
    sx, sy = np.asarray(scale_xy, dtype=np.float64)
    rings = np.stack(
        [
            prof[:, :1] * np.cos(theta)[None, :] * sx,
            prof[:, :1] * np.sin(theta)[None, :] * sy,
            np.repeat(prof[:, 1:2], resolution, axis=1),
        ],
        axis=-1,
    )
    v, t, band = loft(rings)
    return v + np.asarray(center, dtype=np.float64), t, band


def tube(
    path: ArrayLike,
    radius: float | ArrayLike,
    *,
    binormal: ArrayLike = (0.0, 1.0, 0.0),
    resolution: int = 12,
    caps: bool = True,
    aspect: float = 1.0,
) -> Mesh:
    """Sweep a circle (or an ellipse of width ``aspect * radius`` along ``binormal``) along a path.

    ``binormal`` must be roughly perpendicular to the path, as for a path drawn in a plane
    (handles, headbands, straps); the frame is built from it at every path point.
    """
    p = np.asarray(path, dtype=np.float64)
    tangent = np.gradient(p, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    bn = np.asarray(binormal, dtype=np.float64)
    normal = np.cross(tangent, bn)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    bin_ = np.cross(normal, tangent)
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (len(p),))[:, None, None]
    phi = np.linspace(0.0, 2 * np.pi, resolution, endpoint=False)
    rings = p[:, None, :] + r * (
        np.cos(phi)[None, :, None] * normal[:, None, :]
        + aspect * np.sin(phi)[None, :, None] * bin_[:, None, :]
    )
    v, t, _ = loft(rings, caps=caps)
    return v, t


def slab(
    xs: ArrayLike, y_lo: ArrayLike, y_hi: ArrayLike, thickness: float | ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.int32], NDArray[np.int32]]:
    """Return a flat plate in the xy plane between the curves y_lo(x) and y_hi(x), z centred.

    Used for blades: the plate has one rectangular section per x sample. Returns vertices,
    triangles and per triangle the x band index (caps -1 and len(xs) - 1).
    """
    x = np.asarray(xs, dtype=np.float64)
    lo = np.asarray(y_lo, dtype=np.float64)
    hi = np.asarray(y_hi, dtype=np.float64)
    h = np.broadcast_to(np.asarray(thickness, dtype=np.float64), x.shape) / 2
    rings = np.stack(
        [
            np.stack([x, lo, -h], -1),
            np.stack([x, hi, -h], -1),
            np.stack([x, hi, h], -1),
            np.stack([x, lo, h], -1),
        ],
        axis=1,
    )
    return loft(rings, caps=True)


def boxes(centers: ArrayLike, sizes: ArrayLike) -> Mesh:
    """Return many axis-aligned boxes (K, 3) centres and (K, 3) sizes as one mesh, vectorised."""
    c = np.asarray(centers, dtype=np.float64).reshape(-1, 3)
    s = np.broadcast_to(np.asarray(sizes, dtype=np.float64), c.shape)
    unit, tri = box((1.0, 1.0, 1.0))
    v = unit[None, :, :] * s[:, None, :] + c[:, None, :]  # (K, 8, 3)
    t = tri[None, :, :] + (np.arange(len(c)) * len(unit))[:, None, None]
    return v.reshape(-1, 3), t.reshape(-1, 3).astype(np.int32)


def quad(corners: ArrayLike) -> Mesh:
    """Return the two triangles of a planar quad given by its 4 corners in order."""
    v = np.asarray(corners, dtype=np.float64).reshape(4, 3)
    return v, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32)


def open_box(
    size: ArrayLike, wall: float, center_bottom: ArrayLike = ORIGIN
) -> tuple[NDArray[np.float64], NDArray[np.int32], NDArray[np.int32]]:
    """Return a box open at its front (-y face) with walls of thickness ``wall``.

    Tags per triangle: 0 outer sides, back and bottom, 1 outer top, 2 inside, 3 front rim.
    ``center_bottom`` is the centre of the bottom face.
    """
    w, d, h = (float(s) for s in np.asarray(size, dtype=np.float64))
    x0, x1, y0, y1, z0, z1 = -w / 2, w / 2, -d / 2, d / 2, 0.0, h
    a0, a1, b1, c0, c1 = x0 + wall, x1 - wall, y1 - wall, z0 + wall, z1 - wall
    faces: list[tuple[list[list[float]], int]] = [
        ([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0]], 0),  # bottom
        ([[x0, y0, z1], [x0, y1, z1], [x1, y1, z1], [x1, y0, z1]], 1),  # top
        ([[x0, y0, z0], [x0, y1, z0], [x0, y1, z1], [x0, y0, z1]], 0),  # left
        ([[x1, y0, z0], [x1, y0, z1], [x1, y1, z1], [x1, y1, z0]], 0),  # right
        ([[x0, y1, z0], [x1, y1, z0], [x1, y1, z1], [x0, y1, z1]], 0),  # back
        ([[a0, y0, c0], [a0, b1, c0], [a1, b1, c0], [a1, y0, c0]], 2),  # inner floor
        ([[a0, y0, c1], [a1, y0, c1], [a1, b1, c1], [a0, b1, c1]], 2),  # inner ceiling
        ([[a0, y0, c0], [a0, y0, c1], [a0, b1, c1], [a0, b1, c0]], 2),  # inner left
        ([[a1, y0, c0], [a1, b1, c0], [a1, b1, c1], [a1, y0, c1]], 2),  # inner right
        ([[a0, b1, c0], [a1, b1, c0], [a1, b1, c1], [a0, b1, c1]], 2),  # inner back
        ([[x0, y0, z0], [x1, y0, z0], [a1, y0, c0], [a0, y0, c0]], 3),  # rim bottom
        ([[x0, y0, z1], [a0, y0, c1], [a1, y0, c1], [x1, y0, z1]], 3),  # rim top
        ([[x0, y0, z0], [a0, y0, c0], [a0, y0, c1], [x0, y0, z1]], 3),  # rim left
        ([[x1, y0, z0], [x1, y0, z1], [a1, y0, c1], [a1, y0, c0]], 3),  # rim right
    ]
    verts = np.asarray([f[0] for f in faces], dtype=np.float64).reshape(-1, 3)
    base = np.arange(len(faces))[:, None] * 4
    tris = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]]).astype(np.int32)
    tags = np.concatenate([[f[1] for f in faces]] * 2).astype(np.int32)
    return verts + np.asarray(center_bottom, dtype=np.float64), tris, tags


def arc(
    center: ArrayLike,
    radius_u: float,
    radius_v: float,
    u: ArrayLike,
    v: ArrayLike,
    start: float,
    stop: float,
    *,
    n: int = 16,
) -> NDArray[np.float64]:
    """Return n points of an elliptic arc ``center + ru cos(a) u + rv sin(a) v``, a in [start, stop]."""
    a = np.linspace(start, stop, n)[:, None]
    return (
        np.asarray(center, dtype=np.float64)
        + radius_u * np.cos(a) * np.asarray(u, dtype=np.float64)
        + radius_v * np.sin(a) * np.asarray(v, dtype=np.float64)
    )


# ---------------------------------------------------------------- assembling parts


class PartMesh:
    """Collect pieces of one object, each tagged with the name of the part it belongs to."""

    def __init__(self, part_names: Sequence[str]) -> None:
        self.part_names = tuple(part_names)
        self._index = {name: i for i, name in enumerate(self.part_names)}
        self._verts: list[NDArray[np.float64]] = []
        self._tris: list[NDArray[np.int32]] = []
        self._parts: list[NDArray[np.int32]] = []
        self._count = 0

    def add(
        self,
        part: str,
        mesh: Mesh,
        *,
        R: ArrayLike | None = None,
        t: ArrayLike | None = None,
        pivot: ArrayLike | None = None,
    ) -> None:
        """Add a whole mesh as part ``part`` (optionally moved by R, t about pivot)."""
        v, tri = mesh[0], mesh[1]
        self._append(
            transform(v, R=R, t=t, pivot=pivot),
            tri,
            np.full(len(tri), self._index[part], dtype=np.int32),
        )

    def add_tagged(
        self,
        mesh: tuple[NDArray[np.float64], NDArray[np.int32], NDArray[np.int32]],
        tag_parts: dict[int, str],
        *,
        default: str | None = None,
        R: ArrayLike | None = None,
        t: ArrayLike | None = None,
        pivot: ArrayLike | None = None,
    ) -> None:
        """Add a mesh whose triangles carry tags; ``tag_parts`` maps tags to part names."""
        v, tri, tags = mesh
        lookup = {k: self._index[p] for k, p in tag_parts.items()}
        fallback = -1 if default is None else self._index[default]
        parts = np.array([lookup.get(int(k), fallback) for k in np.unique(tags)], dtype=np.int32)
        parts_per_tri = parts[np.searchsorted(np.unique(tags), tags)]
        if (parts_per_tri < 0).any():
            raise ValueError(
                f"untagged triangles with tags {sorted(set(tags.tolist()) - set(lookup))}"
            )
        self._append(transform(v, R=R, t=t, pivot=pivot), tri, parts_per_tri)

    def _append(
        self, v: NDArray[np.float64], tri: NDArray[np.int32], parts: NDArray[np.int32]
    ) -> None:
        self._verts.append(v)
        self._tris.append(tri + self._count)
        self._parts.append(parts)
        self._count += len(v)

    def z_max(self) -> float:
        """Return the highest z of the pieces added so far."""
        return float(max(v[:, 2].max() for v in self._verts))

    def arrays(self) -> tuple[NDArray[np.float64], NDArray[np.int32], NDArray[np.int32]]:
        """Return all vertices, triangles and per-triangle part ids."""
        return (
            np.concatenate(self._verts),
            np.concatenate(self._tris).astype(np.int32),
            np.concatenate(self._parts).astype(np.int32),
        )
