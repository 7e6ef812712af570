"""kd_tree: pykdtree's neighbours, each calling thread on one OpenMP thread."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from scipy.spatial import cKDTree

from afford_logs.geometry import kdtree
from afford_logs.geometry.kdtree import kd_tree, kdtree_threads


def test_neighbours_are_scipys() -> None:
    rng = np.random.default_rng(0)
    data, query = rng.random((2000, 3)), rng.random((500, 3))
    dist, idx = kd_tree(data).query(query, k=4)
    ref_dist, ref_idx = cKDTree(data).query(query, k=4)
    assert (idx == ref_idx).all() and np.allclose(dist, ref_dist, rtol=0, atol=1e-12)


def test_every_thread_that_builds_a_tree_queries_on_one_thread() -> None:
    seen: list[tuple[int, int]] = []
    libs = kdtree._openmp_libs()
    if not libs:
        pytest.skip("this pykdtree build has no OpenMP")

    def work() -> None:
        for lib in libs:  # a new thread's own setting, as a machine of 2+ cores gives it
            lib.set_num_threads(2)
        before = kdtree_threads()
        kd_tree(np.zeros((4, 3))).query(np.zeros((1, 3)), k=1)
        seen.append((before, kdtree_threads()))

    threads = [threading.Thread(target=work) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert seen == [(2, 1), (2, 1)]
