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
