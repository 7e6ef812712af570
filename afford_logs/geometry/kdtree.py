"""pykdtree's KD-tree (C), each calling thread's queries on one OpenMP thread.

Every nearest-neighbour search of infer goes through :func:`kd_tree`: the map back, the
model's neighbourhoods, the localizer's fragment merging and support distances. pykdtree
imports in 1 ms (open3d 0.7 s, scipy's spatial module 0.3-0.5 s) and its queries are 1.7x
faster than open3d's and cKDTree's for this work, with the same neighbours.

It brings its own OpenMP runtime (apart from torch's), and OpenMP's thread count is a setting
of each calling thread, read from ``OMP_NUM_THREADS`` or the core count for a thread that set
none: infer's pipeline threads would each start a team of a thread per core for every query,
most of them a few hundred points long, spinning against the model and the geometry for the
same cores (the image localizer took 36-40 ms a frame instead of 26 that way). So each thread
that builds a tree is set to one OpenMP thread first, once; parallelism comes from the
pipeline's stages and from batch's workers.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np
from numpy.typing import NDArray

_pinned = threading.local()
_openmp: list[Any] | None = None  # threadpoolctl controllers of pykdtree's OpenMP runtime


def _openmp_libs() -> list[Any]:
    global _openmp
    if _openmp is None:
        from pykdtree import kdtree  # noqa: F401  (loads its OpenMP runtime)
        from threadpoolctl import ThreadpoolController

        libs = ThreadpoolController().lib_controllers
        _openmp = [lib for lib in libs if "pykdtree" in lib.filepath]
    return _openmp


def kd_tree(points: NDArray[np.floating], *, leafsize: int = 16) -> Any:
    """A pykdtree ``KDTree`` over ``points`` (N, D), float32 or float64 (C-contiguous copy
    made when needed); its ``query(x, k)`` runs on one OpenMP thread in this thread."""
    from pykdtree.kdtree import KDTree

    if not getattr(_pinned, "done", False):
        for lib in _openmp_libs():
            lib.set_num_threads(1)  # omp_set_num_threads: this thread's setting
        _pinned.done = True
    return KDTree(np.ascontiguousarray(points), leafsize=leafsize)


def kdtree_threads() -> int:
    """OpenMP threads a pykdtree query started from this thread uses now (1 where the build
    has no OpenMP)."""
    return min((int(lib.num_threads) for lib in _openmp_libs()), default=1)
