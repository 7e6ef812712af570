"""Procedural shapes: frames, labels, determinism, area-uniform sampling, partial views."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from afford_logs.data.shapes import (
    CATEGORIES,
    PART_NAMES,
    PART_OFFSET,
    PARTS,
    SOURCE_CATEGORIES,
    SOURCE_PARTS,
    TABLETOP_CATEGORIES,
    category_affordances,
    exterior_mask,
    make_shape,
    parts_table_markdown,
    random_viewpoint,
    sample_full,
    sample_partial,
    sample_surface,
    visible_surface,
)
from afford_logs.geometry.normalize import denormalize_points, normalize_points
from afford_logs.labels import AFFORDANCES, HELD_OUT, NONE_ID

DOCS = Path(__file__).resolve().parents[2] / "docs"


def test_categories_cover_anet_and_all_affordances() -> None:
    assert len(CATEGORIES) >= 14
    assert set(TABLETOP_CATEGORIES) <= set(CATEGORIES)
    used = {label for parts in PARTS.values() for _, label in parts}
    assert used - {"none"} == set(AFFORDANCES) - {"none"}
    assert used <= set(AFFORDANCES)
    for category, parts in SOURCE_PARTS.items():
        names = [p for p, _ in parts]
        assert len(names) == len(set(names)), category
        assert category_affordances(category), f"{category} has only none parts"


def test_held_out_labels_occur_on_several_categories() -> None:
    for label in HELD_OUT:
        cats = {c for c, parts in PARTS.items() for _, lab in parts if lab == label}
        assert len(cats) >= 2, (label, cats)


def test_global_part_names_are_consistent() -> None:
    assert len(PART_NAMES) == len(set(PART_NAMES)) == sum(len(p) for p in SOURCE_PARTS.values())
    for category, parts in SOURCE_PARTS.items():
        for k, (part, _) in enumerate(parts):
            assert PART_NAMES[PART_OFFSET[category] + k] == f"{category}/{part}"


@pytest.mark.parametrize("category", SOURCE_CATEGORIES)
def test_shape_frame_and_parts(category: str) -> None:
    extents = []
    seen_parts: set[int] = set()
    for i in range(6):
        shape = make_shape(category, np.random.default_rng([11, i]))
        v = shape.vertices
        assert np.isfinite(v).all()
        assert v[:, 2].min() == pytest.approx(0.0, abs=1e-9)  # resting on z = 0
        center = (v.min(axis=0) + v.max(axis=0)) / 2
        assert np.abs(center[:2]).max() < 1e-9  # centred on x = y = 0
        assert shape.triangles.min() >= 0 and shape.triangles.max() < len(v)
        assert len(shape.triangle_part) == len(shape.triangles)
        assert shape.part_names == tuple(p for p, _ in SOURCE_PARTS[category])
        assert shape.part_affordance == tuple(
            AFFORDANCES.index(label) for _, label in SOURCE_PARTS[category]
        )
        areas = shape.triangle_areas()
        labelled = areas[shape.triangle_label != NONE_ID].sum() / areas.sum()
        if category in CATEGORIES:  # source-set extras (lamp) may be mostly none
            assert labelled > 0.2, f"{category}: only {labelled:.0%} of the surface is labelled"
        seen_parts.update(np.unique(shape.triangle_part[areas > 0]).tolist())
        extents.append(shape.extent)
    ext = np.asarray(extents)
    assert (ext.max(axis=1) > 0.05).all() and (ext.max(axis=1) < 2.5).all(), ext
    assert len(np.unique(ext.round(4), axis=0)) == len(ext), "proportions are not randomised"
    assert len(seen_parts) >= 2
    if category in TABLETOP_CATEGORIES:
        assert ext.max() < 0.9, f"{category} does not fit on a table"


def test_same_seed_same_points_and_labels() -> None:
    def draw(seed: int) -> tuple[dict, dict]:
        rng = np.random.default_rng([seed, 5])
        shape = make_shape("mug", rng)
        return sample_full(shape, n=512, rng=rng), sample_partial(shape, n=512, rng=rng)

    (f1, p1), (f2, p2), (f3, _) = draw(3), draw(3), draw(4)
    for a, b in ((f1, f2), (p1, p2)):
        for key in ("coordinate", "label", "part"):
            np.testing.assert_array_equal(a[key], b[key])
    assert not np.array_equal(f1["coordinate"], f3["coordinate"])


def test_full_sample_is_normalised_and_labelled_from_parts() -> None:
    rng = np.random.default_rng(0)
    shape = make_shape("knife", rng)
    s = sample_full(shape, n=2048, rng=rng)
    assert s["coordinate"].shape == (2048, 3) and s["coordinate"].dtype == np.float32
    assert s["label"].shape == (2048,) and s["label"].dtype == np.int64
    np.testing.assert_allclose(s["coordinate"].mean(axis=0), 0.0, atol=1e-5)
    assert np.linalg.norm(s["coordinate"], axis=1).max() == pytest.approx(1.0, abs=1e-5)
    lut = np.asarray(shape.part_affordance)
    np.testing.assert_array_equal(s["label"], lut[s["part"]])
    assert {AFFORDANCES[k] for k in np.unique(s["label"])} == {"cut", "stab", "grasp", "none"}


def test_surface_sampling_is_area_uniform() -> None:
    rng = np.random.default_rng(1)
    shape = make_shape("chair", rng)
    pts, tri = sample_surface(shape, n=40000, rng=rng)
    areas = shape.triangle_areas()
    expected = np.bincount(shape.triangle_part, weights=areas, minlength=len(shape.part_names))
    got = np.bincount(shape.triangle_part[tri], minlength=len(shape.part_names))
    np.testing.assert_allclose(got / got.sum(), expected / expected.sum(), atol=0.01)
    # each point lies in the plane of its triangle
    v = shape.vertices[shape.triangles[tri]]
    normal = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    dist = np.abs(np.einsum("nd,nd->n", pts - v[:, 0], normal))
    assert dist.max() < 1e-5


@pytest.mark.parametrize("category", CATEGORIES)
def test_partial_view_sees_fewer_surface_regions(category: str) -> None:
    rng = np.random.default_rng([2, CATEGORIES.index(category)])
    shape = make_shape(category, rng)
    pts, tri, visible = visible_surface(shape, n_dense=6000, rng=rng)
    assert 0 < len(visible) < len(tri)
    assert len(np.unique(tri[visible])) < len(np.unique(tri))  # fewer distinct triangles
    # surface regions: 2 cm-scale voxels (1/40 of the object) holding a sample point
    cells = np.floor(pts / (shape.extent.max() / 40)).astype(np.int64)
    all_regions = len(np.unique(cells, axis=0))
    seen_regions = len(np.unique(cells[visible], axis=0))
    assert seen_regions < 0.8 * all_regions, f"{category}: {seen_regions}/{all_regions} regions"


def test_partial_sample_resamples_visible_points() -> None:
    rng = np.random.default_rng(3)
    shape = make_shape("bowl", rng)
    eye = np.array([0.0, 0.0, 1.0])  # straight above: sees the inside, not the foot
    s = sample_partial(shape, n=2048, rng=rng, viewpoint=eye)
    assert s["coordinate"].shape == (2048, 3)
    assert np.linalg.norm(s["coordinate"], axis=1).max() == pytest.approx(1.0, abs=1e-5)
    names = {shape.part_names[k] for k in np.unique(s["part"])}
    assert "inside" in names and "foot" not in names


def test_normalize_round_trip_and_degenerate() -> None:
    pts = np.random.default_rng(0).normal(size=(100, 3)) * 3 + 7
    n, c, s = normalize_points(pts)
    assert np.linalg.norm(n, axis=1).max() == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(denormalize_points(n, c, s), pts, rtol=1e-5, atol=1e-5)
    n, c, s = normalize_points(np.ones((5, 3)))
    assert s == 1.0 and np.isfinite(n).all()
    with pytest.raises(ValueError):
        normalize_points(np.zeros((4, 2)))


def test_unknown_category() -> None:
    with pytest.raises(ValueError, match="unknown shape category"):
        make_shape("spaceship", np.random.default_rng(0))


def test_docs_table_matches_module() -> None:
    text = (DOCS / "shapes.md").read_text()
    assert parts_table_markdown() in text
    assert (DOCS / "shapes.png").is_file()


def test_visibility_methods_agree() -> None:
    """Exact ray casting and open3d's hidden point removal find mostly the same points."""
    shape = make_shape("mug", np.random.default_rng(4))
    eye = np.array([0.25, -0.3, 0.25])
    ray = visible_surface(shape, n_dense=6000, rng=np.random.default_rng(1), viewpoint=eye)
    hpr = visible_surface(
        shape, n_dense=6000, rng=np.random.default_rng(1), viewpoint=eye, method="hpr"
    )
    np.testing.assert_array_equal(ray[0], hpr[0])  # same dense sample
    both = np.intersect1d(ray[2], hpr[2])
    assert len(both) > 0.9 * len(hpr[2])  # hpr's visible points are visible
    assert len(both) > 0.5 * len(ray[2])
    with pytest.raises(ValueError, match="visibility method"):
        visible_surface(shape, n_dense=10, rng=np.random.default_rng(0), method="magic")


def test_full_sample_leaves_out_covered_surface() -> None:
    """The laptop lid under the screen and the base under the keys are never sampled."""
    rng = np.random.default_rng(8)
    shape = make_shape("laptop", rng)
    pts, tri = sample_surface(shape, n=20000, rng=rng)
    outside = exterior_mask(shape, pts, tri)
    assert 0.3 < outside.mean() < 0.95
    # the hidden points are covered: they lie under another part, within a few millimetres
    from afford_logs.geometry.sample import nearest_index

    part = shape.triangle_part[tri]
    hidden = ~outside
    idx = nearest_index(pts[hidden], pts[outside])
    dist = np.linalg.norm(pts[hidden] - pts[outside][idx], axis=1)
    assert np.median(dist) < 0.01
    assert (part[outside][idx] != part[hidden]).mean() > 0.5  # covered by a different part
    full = sample_full(shape, n=2048, rng=rng)
    assert full["coordinate"].shape == (2048, 3)
    every = sample_full(shape, n=2048, rng=rng, exterior=False)
    share = {
        k: np.mean(s["part"] == shape.part_names.index("lid"))
        for k, s in (("exterior", full), ("all", every))
    }
    assert share["exterior"] < share["all"]  # the lid's front face is under the screen


def test_front_facing_objects_are_viewed_from_the_front() -> None:
    rng = np.random.default_rng(0)
    shape = make_shape("display", rng)
    eyes = np.array([random_viewpoint(shape, rng) for _ in range(200)])
    assert (eyes[:, 1] < 0).all()  # the front faces -y
    mug = make_shape("mug", rng)
    eyes = np.array([random_viewpoint(mug, rng) for _ in range(200)])
    assert (eyes[:, 1] > 0).any() and (eyes[:, 1] < 0).any()
    assert (eyes[:, 2] > mug.extent[2] / 2).all()  # from above
