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


@pytest.mark.parametrize("count", [300, 900, 1500, 2000])
def test_small_object_sample_needs_only_a_prefix_of_the_fps_order(count: int) -> None:
    """An object of at most 2048 points: only the FPS order's first max(min(512, N), 2048 % N)
    rows are computed, the rest keep their input order. The model sees the same multiset of
    points and the same 512 centres as with the whole order, so every point gets the same
    prediction (the shipped model, mapped back to each point)."""
    from afford_logs.geometry.sample import fps_order
    from afford_logs.labels import AFFORDANCES
    from afford_logs.model.predictor import load_predictor

    rng = np.random.default_rng(count)
    pts = rng.normal(0, [0.05, 0.03, 0.08], (count, 3)).astype(np.float32)
    pts[rng.integers(0, count, count // 10)] = pts[rng.integers(0, count, count // 10)]  # copies
    idx = farthest_point_sample(pts, 2048)
    whole = np.resize(fps_order(pts, count, quick=True), 2048)  # the whole order
    assert np.array_equal(idx[:512], whole[:512])
    assert np.array_equal(np.sort(idx), np.sort(whole))
    predictor = load_predictor(None)
    labels = list(AFFORDANCES)
    scores = []
    for order in (idx, whole):
        probs = predictor.predict(pts[order][None], labels, fps_sorted=True)[0]  # (2048, L)
        first = np.full(count, -1)
        first[order[::-1]] = np.arange(2047, -1, -1)  # each point's first row in the sample
        scores.append(probs[first])
    assert np.abs(scores[0] - scores[1]).max() < 1e-5
    assert np.array_equal(scores[0].argmax(1), scores[1].argmax(1))


@pytest.mark.parametrize("count", [80, 900, 2000])
def test_quick_fps_order_is_exact_fps_from_its_first_pick(count: int) -> None:
    """fps_order(quick=True) (infer's small objects): a permutation whose first rows are the
    exact greedy FPS order from wherever it starts, as the plain loop's are from row 0."""
    from afford_logs.geometry.sample import fps_order

    pts = np.random.default_rng(count).normal(0, [0.05, 0.03, 0.08], (count, 3)).astype(np.float32)
    n = min(512, count)
    for quick in (False, True):
        order = fps_order(pts, n, quick=quick)
        assert np.array_equal(np.sort(order), np.arange(count))
        picks = [int(order[0])]
        nearest = np.full(count, np.inf)
        for _ in range(n - 1):  # the textbook loop, float64
            d = ((pts.astype(np.float64) - pts[picks[-1]]) ** 2).sum(1)
            nearest = np.minimum(nearest, d)
            picks.append(int(nearest.argmax()))
        assert np.array_equal(order[:n], picks), quick
    assert fps_order(pts, n)[0] == 0
