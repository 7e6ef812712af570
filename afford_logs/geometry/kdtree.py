"""pykdtree's KD-tree (C), every query on one OpenMP thread.

Every nearest-neighbour search of infer goes through :func:`kd_tree`: the map back, the
model's neighbourhoods, the localizer's fragment merging and support distances. pykdtree
imports in 1 ms (open3d 0.7 s, scipy's spatial module 0.3-0.5 s) and its queries are 1.7x
faster than open3d's and cKDTree's for this work, with the same neighbours.

Its queries run in an OpenMP parallel loop, and which OpenMP runtime that is depends on the
import order: its own (bundled with the wheel), or torch's when torch was loaded first (the
loop's symbols then bind to the runtime already in the process). Either way the thread count
is a setting of the calling thread, a thread per core by default: infer's pipeline threads
started a team for every query, most of them a few hundred points long, spinning against the
model and the geometry for the same cores (the image localizer took 60-70 ms a frame instead
of 25-30 that way). So each query sets every OpenMP runtime that was loaded when pykdtree
was to one thread in the calling thread, and puts the settings back after (torch's own
threads in that thread stay as they were); parallelism comes from the pipeline's stages and
from batch's workers.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from typing import Any

import numpy as np
from numpy.typing import NDArray

_openmp: list[Any] | None = None  # threadpoolctl controllers of the OpenMP runtimes


def _openmp_libs() -> list[Any]:
    """The OpenMP runtimes loaded once pykdtree is: those its parallel loop can run on."""
    global _openmp
    if _openmp is None:
        from pykdtree import kdtree  # noqa: F401  (loads its OpenMP runtime)
        from threadpoolctl import ThreadpoolController

        libs = ThreadpoolController().lib_controllers
        _openmp = [lib for lib in libs if lib.user_api == "openmp"]
    return _openmp


_depth = threading.local()  # how many single_thread blocks this thread is inside


@contextlib.contextmanager
def single_thread() -> Iterator[None]:
    """Run the block's queries with every OpenMP runtime loaded with pykdtree at one thread in
    this thread, and put the settings back after (a block inside another is free: the model's
    many small queries of one frame pin once)."""
    depth = getattr(_depth, "n", 0)
    if depth:
        _depth.n = depth + 1
        try:
            yield
        finally:
            _depth.n = depth
        return
    libs = _openmp_libs()
    before = [lib.num_threads for lib in libs]
    for lib in libs:
        lib.set_num_threads(1)  # omp_set_num_threads: this thread's setting
    _depth.n = 1
    try:
        yield
    finally:
        _depth.n = 0
        for lib, n in zip(libs, before, strict=True):
            lib.set_num_threads(n)


class KDTree:
    """A pykdtree ``KDTree`` whose ``query`` runs on one OpenMP thread (see the module)."""

    def __init__(self, points: NDArray[np.floating], *, leafsize: int = 16) -> None:
        from pykdtree.kdtree import KDTree as _Tree

        self._tree = _Tree(np.ascontiguousarray(points), leafsize=leafsize)
        self.n = int(self._tree.n)

    def query(self, x: NDArray[np.floating], k: int = 1) -> tuple[NDArray, NDArray]:
        """(distances, rows) of the ``k`` nearest points to each row of ``x`` (M, D), as
        pykdtree's ``query``: (M,) each for k = 1, (M, k) otherwise; rows uint32."""
        with single_thread():
            return self._tree.query(np.ascontiguousarray(x), k=k)  # type: ignore[no-any-return]


def kd_tree(points: NDArray[np.floating], *, leafsize: int = 16) -> KDTree:
    """A :class:`KDTree` over ``points`` (N, D), float32 or float64 (C-contiguous copy made
    when needed); the queries take the same dtype."""
    return KDTree(points, leafsize=leafsize)
