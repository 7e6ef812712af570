"""Connected components of small graphs and grids, in numpy (the localizers' region finding).

:func:`connected_labels` is union-find by rounds, all edges at once: each component's root is
hooked to the smallest root it touches (``np.minimum.at``), then every node jumps to its root,
until no edge joins two roots. The root left is the smallest node of its component, and the
components are numbered in the order of their smallest node: the numbering of scipy's
``csgraph.connected_components``, and, over the cells of a grid in raster order, of
``ndimage.label``. It spares the localizer scipy's sparse-graph and image modules (0.4 s to
import in every infer run and batch worker) at the same labels.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def connected_labels(
    src: NDArray[np.int64], dst: NDArray[np.int64], count: int
) -> NDArray[np.int64]:
    """(count,) the component of each of ``count`` nodes linked by the undirected edges
    ``(src[k], dst[k])``, numbered 0, 1, ... in the order of each component's smallest node."""
    parent = np.arange(count, dtype=np.int64)
    u = np.asarray(src, np.int64).reshape(-1)
    v = np.asarray(dst, np.int64).reshape(-1)
    while u.size:
        ru, rv = parent[u], parent[v]  # roots: every node points at its root between rounds
        live = ru != rv
        if not live.any():
            break
        u, v, ru, rv = u[live], v[live], ru[live], rv[live]
        np.minimum.at(parent, np.maximum(ru, rv), np.minimum(ru, rv))
        while True:  # pointer jumping: parents only ever point at smaller nodes
            up = parent[parent]
            if np.array_equal(up, parent):
                break
            parent = up
    root = parent == np.arange(count)  # a component's root is its smallest node
    return (np.cumsum(root) - 1)[parent]  # type: ignore[no-any-return]


def grid_patches(cells: NDArray[np.int64], grow: int = 0) -> tuple[NDArray[np.int64], int]:
    """Label the occupied cells of a 2D grid: (N,) the patch of each row of ``cells`` (N, 2)
    (non-negative integer cells, repeats allowed) and the number of patches.

    ``ndimage.label`` (8-connected) of the grid dilated ``grow`` times by a 3x3 square, read
    at the occupied cells, numbered from 0 in raster order of each patch's first cell as
    ``ndimage.label`` numbers them from 1. The same way as the image localizer's pixels: the
    grown grid's runs along its rows, joined to the runs of the next row they touch (8
    neighbours), then :func:`connected_labels` over the runs.
    """
    cells = np.asarray(cells, np.int64).reshape(-1, 2)
    if len(cells) == 0:
        return np.zeros(0, np.int64), 0
    height = int(cells[:, 0].max()) + 1 + 2 * grow
    width = int(cells[:, 1].max()) + 2 + 2 * grow  # a last column left empty: runs end there
    grid = np.zeros((height, width), bool)
    grid[cells[:, 0] + grow, cells[:, 1] + grow] = True
    for _ in range(grow):  # one 3x3 dilation: the rows, then the columns, by one cell
        grown = grid.copy()
        grown[1:] |= grid[:-1]
        grown[:-1] |= grid[1:]
        grid = grown.copy()
        grid[:, 1:] |= grown[:, :-1]  # (set cells reach column width - 2 at most: the last
        grid[:, :-1] |= grown[:, 1:]  # stays empty)
    flat = grid.reshape(-1)
    starts = flat.copy()
    starts[1:] &= ~flat[:-1]
    run = np.cumsum(starts) - 1  # (H * W,) the run of every set cell, in raster order
    at = np.flatnonzero(flat)
    src, dst = [], []
    for dc in (-1, 0, 1):  # the row below: each set cell's three lower neighbours
        below = at + (width + dc)
        inside = below < flat.size
        cell, below = at[inside], below[inside]
        joined = flat[below]
        a, b = run[cell[joined]], run[below[joined]]
        new = np.ones(len(a), bool)  # a run along a run below joins it once
        new[1:] = (a[1:] != a[:-1]) | (b[1:] != b[:-1])
        src.append(a[new])
        dst.append(b[new])
    labels = connected_labels(np.concatenate(src), np.concatenate(dst), int(run[at[-1]]) + 1)
    return labels[run[(cells[:, 0] + grow) * width + cells[:, 1] + grow]], int(labels.max()) + 1
