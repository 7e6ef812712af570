"""kd_tree: pykdtree's neighbours, each query on one OpenMP thread."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from scipy.spatial import cKDTree

from afford_logs.geometry import kdtree
from afford_logs.geometry.kdtree import kd_tree


def test_neighbours_are_scipys() -> None:
    rng = np.random.default_rng(0)
    data, query = rng.random((2000, 3)), rng.random((500, 3))
    dist, idx = kd_tree(data).query(query, k=4)
    ref_dist, ref_idx = cKDTree(data).query(query, k=4)
    assert (idx == ref_idx).all() and np.allclose(dist, ref_dist, rtol=0, atol=1e-12)
    one_dist, one_idx = kd_tree(data.astype(np.float32)).query(query.astype(np.float32), k=1)
    assert one_idx.shape == (500,) and (one_idx == ref_idx[:, 0]).mean() > 0.99


def test_a_query_runs_on_one_openmp_thread_and_puts_the_settings_back() -> None:
    """Every OpenMP runtime (torch's too, which pykdtree's loop binds to when torch came
    first) at 1 thread during the query, in any thread; the thread's own settings after."""
    import torch  # noqa: F401  (its OpenMP runtime in the process, as in infer)

    libs = kdtree._openmp_libs()
    if not libs:
        pytest.skip("this pykdtree build has no OpenMP")
    seen: list[tuple[list[int], list[int]]] = []

    def work() -> None:
        for lib in libs:  # a thread's own setting, as a machine of 2+ cores gives it
            lib.set_num_threads(2)
        tree = kd_tree(np.random.default_rng(1).random((100, 3)))
        inner = tree._tree
        during: list[int] = []

        class Probe:
            n = inner.n

            def query(self, x: np.ndarray, k: int = 1) -> tuple[np.ndarray, np.ndarray]:
                during.extend(lib.num_threads for lib in libs)
                return inner.query(x, k=k)  # type: ignore[no-any-return]

        tree._tree = Probe()  # type: ignore[assignment]
        tree.query(np.zeros((3, 3)), k=2)
        seen.append((during, [lib.num_threads for lib in libs]))

    threads = [threading.Thread(target=work) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert seen == [([1] * len(libs), [2] * len(libs))] * 2
