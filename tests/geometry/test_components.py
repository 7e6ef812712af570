"""Components: the same labels as scipy's csgraph and ndimage, which the localizers used."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from afford_logs.geometry.components import connected_labels, grid_patches


@pytest.mark.parametrize("seed", range(6))
def test_connected_labels_are_scipys(seed: int) -> None:
    rng = np.random.default_rng(seed)
    count = int(rng.integers(1, 3000))
    edges = int(rng.integers(0, 2 * count))
    src, dst = rng.integers(0, count, edges), rng.integers(0, count, edges)
    if seed == 0:  # one long chain, in scrambled order: many rounds of hooking
        order = rng.permutation(count)
        src, dst = order[:-1], order[1:]
    graph = coo_matrix((np.ones(len(src), np.int8), (src, dst)), shape=(count, count))
    expected = connected_components(graph, directed=False)[1]
    assert (connected_labels(src, dst, count) == expected).all()


def test_connected_labels_without_edges() -> None:
    assert connected_labels(np.zeros(0, np.int64), np.zeros(0, np.int64), 4).tolist() == [
        0, 1, 2, 3,
    ]  # fmt: skip


@pytest.mark.parametrize(("seed", "grow"), [(s, g) for s in range(5) for g in (0, 1, 2)])
def test_grid_patches_are_ndimage_labels_of_the_grown_grid(seed: int, grow: int) -> None:
    rng = np.random.default_rng(seed)
    shape = rng.integers(5, 60, 2)
    cells = rng.integers(0, shape, (int(rng.integers(1, 400)), 2)) + grow
    grid = np.zeros(cells.max(axis=0) + 1 + grow, bool)  # as largest_patch built it
    grid[cells[:, 0], cells[:, 1]] = True
    square = np.ones((3, 3), bool)
    grown = ndimage.binary_dilation(grid, square, iterations=grow) if grow else grid
    labels, count = ndimage.label(grown, structure=square)
    ours, ours_count = grid_patches(cells - grow, grow)
    assert ours_count == count
    assert (ours == labels[cells[:, 0], cells[:, 1]] - 1).all()
