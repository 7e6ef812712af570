"""Farthest point sampling, normalisation as in training, and mapping predictions back."""

from __future__ import annotations

import numpy as np
import pytest

from afford_logs.geometry.sample import (
    farthest_point_sample,
    nearest_index,
    nearest_sample,
    propagate_to_points,
)


def test_fps_returns_distinct_rows_spread_over_the_object() -> None:
    rng = np.random.default_rng(0)
    # a dense cluster plus a few far points: FPS must pick the far ones
    dense = rng.normal(0, 0.01, (10_000, 3))
    far = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    pts = np.vstack([dense, far]).astype(np.float32)
    idx = farthest_point_sample(pts, 2048)
    assert idx.shape == (2048,) and idx.dtype == np.int64
    assert len(np.unique(idx)) == 2048
    assert set(range(10_000, 10_004)) <= set(idx.tolist())
    # deterministic
    assert (farthest_point_sample(pts, 2048) == idx).all()


def test_fps_pads_small_sets_by_repetition() -> None:
    pts = np.random.default_rng(1).uniform(0, 1, (300, 3)).astype(np.float32)
    idx = farthest_point_sample(pts, 2048)
    assert idx.shape == (2048,)
    assert set(idx.tolist()) == set(range(300))
    with pytest.raises(ValueError):
        farthest_point_sample(np.zeros((0, 3), np.float32))


def test_propagation_gives_each_point_its_nearest_sample() -> None:
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 1, (20_000, 3)).astype(np.float32)
    idx = farthest_point_sample(pts, 256)
    sampled = pts[idx]
    values = np.arange(256)
    out = propagate_to_points(pts, sampled, values)
    assert out.shape == (20_000,)
    # sampled points get their own value
    assert (out[idx] == values).all()
    # brute force check on a subset
    sub = pts[:500]
    brute = np.linalg.norm(sub[:, None] - sampled[None], axis=2).argmin(axis=1)
    assert (nearest_index(sub, sampled) == brute).all()
    # multi-column values (scores) go along
    scores = rng.random((256, 4)).astype(np.float32)
    assert propagate_to_points(pts, sampled, scores).shape == (20_000, 4)
    with pytest.raises(ValueError):
        propagate_to_points(pts, sampled, values[:10])


def test_nearest_sample_of_a_small_object_is_its_first_copy() -> None:
    """At most 2048 points: every point is sampled (the sample repeats), and each takes the
    first copy of itself in FPS order, not whichever copy a KD-tree finds first."""
    pts = np.random.default_rng(5).uniform(0, 1, (700, 3)).astype(np.float32)
    sample = farthest_point_sample(pts, 2048)
    near = nearest_sample(pts, sample)
    assert (sample[near] == np.arange(700)).all()  # itself
    first = {}
    for pos, row in enumerate(sample.tolist()):
        first.setdefault(row, pos)
    assert near.tolist() == [first[r] for r in range(700)]  # its first copy
    # a larger object: the KD-tree's nearest, as a brute force finds it
    big = np.random.default_rng(6).uniform(0, 1, (3000, 3)).astype(np.float32)
    sample = farthest_point_sample(big, 2048)
    near = nearest_sample(big, sample)
    brute = np.linalg.norm(big[:400, None] - big[sample][None], axis=2).argmin(axis=1)
    assert (near[:400] == brute).all() and (near[sample] == np.arange(2048)).all()


@pytest.mark.parametrize("count", [700, 5000, 25_000])
def test_fps_prefix_is_in_greedy_selection_order(count: int) -> None:
    """Every prefix of the first 512 indices is an FPS sample (what the model's levels take)."""
    pts = np.random.default_rng(4).uniform(-1, 1, (count, 3)).astype(np.float32)
    idx = farthest_point_sample(pts, 2048)
    chosen = pts[idx]
    pool = chosen if count >= 2048 else pts
    for k in (1, 2, 10, 100, 511):
        d_prefix = np.linalg.norm(pool[:, None] - chosen[None, :k], axis=2).min(axis=1)
        # point k is (one of) the farthest from the first k
        assert np.isclose(np.linalg.norm(chosen[k] - chosen[:k], axis=1).min(), d_prefix.max())
