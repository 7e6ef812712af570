"""Per-cloud arrays computed once and kept on disk: FPS orders, neighbourhoods, teacher features.

Training revisits every cloud once per epoch, but the expensive, parameter-free part of a
point network's forward pass (the FPS order, the ball-query / kNN indices of every level, the
3-NN interpolation of every decoder step) depends on the cloud alone; so does a frozen
teacher's output. :func:`cached_arrays` computes such arrays once per cloud, in chunks, and
keeps them as ``.npy`` files that are memory-mapped on the next run. A cache entry is a folder
named by the sha256 of its key (the dataset's content digest, the settings that determine the
arrays, and :data:`CACHE_VERSION`); it is built under a temporary name and renamed when
complete, so an interrupted build is never read. A different key (another dataset, other
sampling settings, another teacher checkpoint) is another folder: nothing stale is reused.

Neighbour sets and inverse-distance weights do not change under rotation, translation and
uniform scale of a cloud, so a cached structure serves every such augmentation of it (the
augmentation is applied to the coordinates after grouping). Ball queries use a fixed radius:
a uniform scale after grouping is then the same as a ball of radius r / s, still a valid
neighbourhood of the augmented cloud.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import uuid
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

CACHE_VERSION = 1
"""Bump when the code that computes cached arrays changes meaning."""

CACHE_DIR_NAME = ".afford-cache"


def array_digest(*arrays: NDArray[Any]) -> str:
    """Return the sha256 of arrays' shapes, dtypes and bytes (a dataset's content digest)."""
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.shape}|{a.dtype.str}|".encode())
        h.update(memoryview(a).cast("B"))
    return h.hexdigest()


def file_digest(path: str | Path) -> str:
    """Return the sha256 of a file's bytes (a checkpoint's identity)."""
    h = hashlib.sha256()
    with Path(path).open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def cache_root(data_dir: str | Path) -> Path:
    """Return where caches of a dataset live: beside it, or the user cache when not writable."""
    beside = Path(data_dir) / CACHE_DIR_NAME
    try:
        beside.mkdir(exist_ok=True)
        probe = beside / f".probe-{uuid.uuid4().hex}"
        probe.touch()
        probe.unlink()
        return beside
    except OSError:
        base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
        root = base / "afford-logs"
        root.mkdir(parents=True, exist_ok=True)
        return root


def cached_arrays(
    *,
    root: str | Path,
    name: str,
    key: Mapping[str, Any],
    count: int,
    compute: Callable[[int, int], dict[str, NDArray[Any]]],
    chunk: int = 64,
    progress: bool = False,
) -> dict[str, NDArray[Any]]:
    """Return ``{array name: (count, ...) memory-mapped array}``, computing it when not cached.

    ``compute(start, stop)`` returns the arrays of rows ``start:stop`` (every call the same
    names, dtypes and trailing shapes). ``key`` (JSON-able) says what the arrays depend on;
    ``name`` prefixes the folder for people looking at the cache.
    """
    root = Path(root)
    digest = hashlib.sha256(
        json.dumps({"version": CACHE_VERSION, "count": count, **key}, sort_keys=True).encode()
    ).hexdigest()[:20]
    final = root / f"{name}-{digest}"
    meta = final / "meta.json"
    if meta.is_file():
        names = json.loads(meta.read_text())["arrays"]
        return {n: np.load(final / f"{n}.npy", mmap_mode="r") for n in names}
    root.mkdir(parents=True, exist_ok=True)
    tmp = root / f".{name}-{digest}.{uuid.uuid4().hex[:8]}.partial"
    tmp.mkdir()
    try:
        _fill(tmp, count=count, compute=compute, chunk=chunk, progress=progress, desc=name)
        (tmp / "meta.json").write_text(json.dumps({**key, "arrays": _names(tmp)}, sort_keys=True))
        try:
            tmp.rename(final)
        except OSError:  # another process finished the same entry first: keep theirs
            if not (final / "meta.json").is_file():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return cached_arrays(root=root, name=name, key=key, count=count, compute=compute)


def _names(folder: Path) -> list[str]:
    return sorted(p.stem for p in folder.glob("*.npy"))


def _fill(
    folder: Path,
    *,
    count: int,
    compute: Callable[[int, int], dict[str, NDArray[Any]]],
    chunk: int,
    progress: bool,
    desc: str,
) -> None:
    from tqdm import tqdm

    outs: dict[str, NDArray[Any]] = {}
    for start in tqdm(
        range(0, count, chunk), desc=f"cache {desc}", disable=not progress, leave=False
    ):
        stop = min(start + chunk, count)
        part = compute(start, stop)
        for n, a in part.items():
            if n not in outs:
                outs[n] = np.lib.format.open_memmap(
                    folder / f"{n}.npy", mode="w+", dtype=a.dtype, shape=(count, *a.shape[1:])
                )
            outs[n][start:stop] = a
    for a in outs.values():
        a.flush()  # type: ignore[attr-defined]


# ---------------------------------------------------------------------------------------------
# What is cached for training


def index_dtype(n: int) -> np.dtype[Any]:
    """The smallest integer type that holds indices into ``n`` points."""
    return np.dtype(np.int16) if n <= np.iinfo(np.int16).max else np.dtype(np.int32)


def structure_arrays(
    net: nn.Module, points: NDArray[np.float32], start: int, stop: int
) -> dict[str, NDArray[Any]]:
    """Run ``net.structure`` on FPS-ordered ``points[start:stop]`` (B, N, 3); numpy, compact."""
    with torch.inference_mode():
        st = net.structure(torch.from_numpy(np.ascontiguousarray(points[start:stop])))
    small = index_dtype(points.shape[1])
    return {
        k: v.numpy().astype(small) if not v.is_floating_point() else v.numpy().astype(np.float32)
        for k, v in st.items()
    }


def batch_tensors(
    arrays: Mapping[str, NDArray[Any]], rows: NDArray[np.int64], device: torch.device | str
) -> dict[str, torch.Tensor]:
    """Gather ``rows`` of cached arrays as tensors: indices int64, everything else float32."""
    out = {}
    for k, a in arrays.items():
        t = torch.from_numpy(np.ascontiguousarray(a[np.sort(rows)][_unsort(rows)]))
        out[k] = (t.long() if not t.is_floating_point() else t.float()).to(device)
    return out


def _unsort(rows: NDArray[np.int64]) -> NDArray[np.int64]:
    """Positions in ``sort(rows)`` of each of ``rows`` (memmaps read fastest in order)."""
    return np.argsort(np.argsort(rows, kind="stable"), kind="stable")


def sampling_settings(net: nn.Module) -> dict[str, Any]:
    """The settings of a backbone that determine its structure (not its widths)."""
    cfg = getattr(net, "cfg", None)
    if cfg is None:
        raise TypeError(f"{type(net).__name__} has no config")
    keep = {}
    for field, value in vars(cfg).items():
        if field == "levels":  # student: (centres, neighbours, widths) -> (centres, neighbours)
            keep[field] = [list(lvl[:2]) for lvl in value]
        elif any(s in field for s in ("npoint", "radius", "radii", "nsample")):
            keep[field] = value
    return {"backbone": type(net).__name__, **keep}


# ---------------------------------------------------------------------------------------------
# Training splits


def fps_order_arrays(points: NDArray[np.float32], start: int, stop: int) -> dict[str, NDArray[Any]]:
    """FPS orders (B, N) of ``points[start:stop]``, compact (see ``model.sampling``)."""
    from afford_logs.model.sampling import FPS_PREFIX, fps_order_batch

    order = fps_order_batch(points[start:stop], FPS_PREFIX)
    return {"order": order.astype(index_dtype(points.shape[1]))}


@dataclass(frozen=True, eq=False)
class TrainingSplit:
    """Clouds ready for training: FPS-ordered points, targets, and per-cloud cached arrays.

    ``points`` (M, N, 3) float32 in FPS order, ``targets`` (M, N) int64 in the same order;
    ``structure`` the backbone's neighbourhoods (memory-mapped, empty when not cached: the
    network then computes them each step); ``extra`` other per-cloud arrays (the frozen
    teacher's distillation targets). ``digest`` identifies the clouds (cache keys).
    """

    points: NDArray[np.float32]
    targets: NDArray[np.int64]
    structure: dict[str, NDArray[Any]]
    extra: dict[str, NDArray[Any]]
    digest: str

    def __len__(self) -> int:
        return len(self.points)


def prepare_split(
    points: NDArray[np.float32],
    targets: NDArray[np.int64],
    *,
    net: nn.Module,
    root: str | Path | None,
    progress: bool = False,
) -> TrainingSplit:
    """FPS-order every cloud and compute its structure for ``net``, cached under ``root``.

    ``root`` None keeps everything in memory and leaves the structure to the network (the
    uncached path). Each cloud's arrays are computed once, whatever the number of epochs.
    """
    from afford_logs.model.sampling import FPS_PREFIX

    digest = array_digest(points)
    count = len(points)
    if root is None:
        order = fps_order_arrays(points, 0, count)["order"]
    else:
        order = cached_arrays(
            root=root,
            name="fps",
            key={"data": digest, "fps_prefix": FPS_PREFIX},
            count=count,
            compute=lambda a, b: fps_order_arrays(points, a, b),
            chunk=256,
            progress=progress,
        )["order"]
    order = np.asarray(order, np.int64)
    ordered = np.ascontiguousarray(np.take_along_axis(points, order[..., None], axis=1))
    tgt = np.take_along_axis(targets, order, axis=1)
    structure: dict[str, NDArray[Any]] = {}
    if root is not None:
        structure = cached_arrays(
            root=root,
            name="structure",
            key={"data": digest, **sampling_settings(net)},
            count=count,
            compute=lambda a, b: structure_arrays(net, ordered, a, b),
            progress=progress,
        )
    return TrainingSplit(points=ordered, targets=tgt, structure=structure, extra={}, digest=digest)


def concat_splits(splits: list[TrainingSplit]) -> TrainingSplit:
    """One split from several (datasets trained together); arrays are loaded into memory."""
    if len(splits) == 1:
        return splits[0]
    keys = [set(s.structure) for s in splits] + [set(s.extra) for s in splits]
    if any(k != keys[0] for k in keys[: len(splits)]) or any(
        k != keys[len(splits)] for k in keys[len(splits) :]
    ):
        raise ValueError("splits to join must carry the same cached arrays")
    n_points = {s.points.shape[1] for s in splits}
    if len(n_points) != 1:
        raise ValueError(f"splits to join have different point counts {sorted(n_points)}")
    return TrainingSplit(
        points=np.concatenate([s.points for s in splits]),
        targets=np.concatenate([s.targets for s in splits]),
        structure={
            k: np.concatenate([s.structure[k] for s in splits]) for k in splits[0].structure
        },
        extra={k: np.concatenate([s.extra[k] for s in splits]) for k in splits[0].extra},
        digest=hashlib.sha256("".join(s.digest for s in splits).encode()).hexdigest(),
    )
