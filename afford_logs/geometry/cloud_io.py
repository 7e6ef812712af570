"""Read single point clouds (.ply, .pcd, .npy) and write coloured .ply clouds.

Reading .ply / .pcd goes through open3d; a file that is not a point cloud (unreadable, or
zero points) raises :class:`CloudError` with one line. Writing builds a numpy structured array
and writes it as binary little-endian PLY, with per-point ``label_id`` and ``score`` beside the
colour, so the file opens in any viewer and still carries the numbers.
"""

from __future__ import annotations

from pathlib import Path
from typing import BinaryIO

import numpy as np
from numpy.typing import NDArray

from afford_logs.errors import AffordLogsError
from afford_logs.inputs import check_input

CLOUD_SUFFIXES: tuple[str, ...] = (".ply", ".pcd", ".npy")


class CloudError(AffordLogsError):
    """A file is not a readable point cloud."""


def read_cloud(path: str | Path, *, finite_only: bool = True) -> NDArray[np.float32]:
    """Return the (N, 3) float32 points of a .ply, .pcd or .npy (N, 3) file (N >= 1).

    Points with a nan or inf coordinate are dropped, unless ``finite_only`` is false (then
    every row of the file is returned, in order); at least one point must be finite.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in CLOUD_SUFFIXES:
        raise CloudError(
            f"{path.name}: unsupported point-cloud file type {suffix or '(none)'!r}; "
            "use .ply, .pcd or .npy (N, 3)"
        )
    if not path.is_file():
        raise CloudError(f"{path}: no such file")
    check_input(path, what="point cloud", error=CloudError)
    if suffix == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as err:
            raise CloudError(
                f"{path.name} is not a numpy array file: {err}".splitlines()[0]
            ) from err
        if arr.ndim != 2 or arr.shape[1] != 3 or not np.issubdtype(arr.dtype, np.number):
            raise CloudError(
                f"{path.name}: expected a numeric (N, 3) array, got {arr.dtype} {arr.shape}"
            )
        points = arr.astype(np.float32)
    else:
        import open3d as o3d

        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            cloud = o3d.io.read_point_cloud(str(path))  # type: ignore[arg-type]
        points = np.asarray(cloud.points, dtype=np.float32)
    if len(points) == 0:
        raise CloudError(f"{path.name} is not a point cloud (no points could be read)")
    finite = np.isfinite(points).all(axis=1)
    if not finite.any():
        raise CloudError(f"{path.name}: every point has a non-finite coordinate")
    return points[finite] if finite_only and not finite.all() else points


def write_colored_ply(
    stream: BinaryIO,
    points: NDArray[np.float32],
    colors: NDArray[np.uint8],
    *,
    label_ids: NDArray[np.int64] | None = None,
    scores: NDArray[np.float32] | None = None,
) -> None:
    """Write (N, 3) points with (N, 3) uint8 colours (and label ids / scores) as binary PLY."""
    fields = [
        ("x", "<f4"),
        ("y", "<f4"),
        ("z", "<f4"),
        ("red", "u1"),
        ("green", "u1"),
        ("blue", "u1"),
    ]
    if label_ids is not None:
        fields.append(("label_id", "<i4"))
    if scores is not None:
        fields.append(("score", "<f4"))
    rec = np.empty(len(points), dtype=fields)
    rec["x"], rec["y"], rec["z"] = points[:, 0], points[:, 1], points[:, 2]
    rec["red"], rec["green"], rec["blue"] = colors[:, 0], colors[:, 1], colors[:, 2]
    if label_ids is not None:
        rec["label_id"] = label_ids
    if scores is not None:
        rec["score"] = scores
    ply_types = {"<f4": "float", "u1": "uchar", "<i4": "int"}
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(points)}"]
    header += [f"property {ply_types[t]} {name}" for name, t in fields]
    header.append("end_header")
    stream.write(("\n".join(header) + "\n").encode("ascii"))
    stream.write(rec.tobytes())
