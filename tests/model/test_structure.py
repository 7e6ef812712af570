"""Cached structure: the cached forward equals the uncached one, the cache is keyed and atomic."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
import torch
from small_nets import SMALL_NETS, clouds

from afford_logs.model.augment import AugmentConfig, augment, random_rotations
from afford_logs.model.backbones import StudentConfig, StudentNet, TeacherConfig, TeacherNet
from afford_logs.model.distill import (
    DistillConfig,
    Distiller,
    anchor_neighbours,
    teacher_targets,
)
from afford_logs.model.network import AffordanceNet, ModelConfig
from afford_logs.model.sampling import fps_order_batch
from afford_logs.model.structure import (
    array_digest,
    batch_tensors,
    cached_arrays,
    sampling_settings,
    structure_arrays,
)


def _features(net: torch.nn.Module, x: torch.Tensor, st: dict | None) -> torch.Tensor:
    if isinstance(net, TeacherNet):
        return net.features(x, fps_sorted=True, structure=st)
    return net(x, fps_sorted=True, structure=st)


@pytest.mark.parametrize("name", sorted(SMALL_NETS))
def test_cached_forward_equals_uncached(name: str, tmp_path: Path) -> None:
    torch.manual_seed(0)
    net = SMALL_NETS[name]().eval()
    pts = clouds(3, fps_sorted=True)
    arrays = cached_arrays(
        root=tmp_path,
        name="structure",
        key={"data": array_digest(pts), **sampling_settings(net)},
        count=len(pts),
        compute=lambda a, b: structure_arrays(net, pts, a, b),
        chunk=2,
    )
    assert all(isinstance(a, np.memmap) for a in arrays.values())  # read back from disk
    rows = np.array([2, 0], np.int64)
    st = batch_tensors(arrays, rows, "cpu")
    x = torch.from_numpy(pts[rows])
    with torch.inference_mode():
        cached = _features(net, x, st)
        uncached = _features(net, x, None)
    torch.testing.assert_close(cached, uncached, rtol=0, atol=1e-6)


def test_training_mode_gradients_equal_with_cached_structure() -> None:
    torch.manual_seed(0)
    net = AffordanceNet(
        ModelConfig(
            backbone="student",
            backbone_config=asdict(StudentConfig(out_dim=32, aggregation="max")),
        )
    ).train()
    x = torch.from_numpy(clouds(4, n=512, seed=1, fps_sorted=True))
    text = torch.randn(5, 32)
    grads = []
    for st in (None, net.backbone.structure(x)):
        net.zero_grad()
        log_probs, _ = net(x, text, fps_sorted=True, structure=st)
        log_probs[..., 0].mean().backward()
        grads.append(torch.cat([p.grad.reshape(-1) for p in net.parameters()]))
    torch.testing.assert_close(grads[0], grads[1], rtol=1e-5, atol=1e-7)


def test_structure_unchanged_by_rotation_and_uniform_scale() -> None:
    """What makes caching exact under the training augmentation."""
    net = StudentNet(StudentConfig(out_dim=16, aggregation="max"))
    x = torch.from_numpy(clouds(2, seed=3, fps_sorted=True))
    cfg = AugmentConfig(jitter=0.0)
    moved = augment(x, cfg, generator=torch.Generator().manual_seed(7))
    assert not torch.allclose(moved, x)
    a, b = net.structure(x), net.structure(moved)
    for key in a:
        if key.startswith("knn") or key.endswith(".idx"):
            assert torch.equal(a[key].sort(-1).values, b[key].sort(-1).values), key
        else:
            torch.testing.assert_close(
                a[key].sort(-1).values, b[key].sort(-1).values, atol=1e-4, rtol=1e-4
            )


def test_cache_key_separates_datasets_and_settings(tmp_path: Path) -> None:
    pts = clouds(2, n=256, fps_sorted=True)
    calls = []

    def compute(a: int, b: int) -> dict[str, np.ndarray]:
        calls.append((a, b))
        return {"x": pts[a:b, :, 0].copy()}

    def get(key: dict) -> dict[str, np.ndarray]:
        return cached_arrays(root=tmp_path, name="t", key=key, count=2, compute=compute)

    first = get({"data": array_digest(pts), "k": 16})
    get({"data": array_digest(pts), "k": 16})
    assert len(calls) == 1  # second call read the cache
    get({"data": array_digest(pts), "k": 24})
    get({"data": array_digest(pts[::-1].copy()), "k": 16})
    assert len(calls) == 3
    np.testing.assert_array_equal(first["x"], pts[:, :, 0])
    assert not list(tmp_path.glob(".*partial"))


def test_interrupted_build_leaves_nothing_under_the_final_name(tmp_path: Path) -> None:
    def compute(a: int, b: int) -> dict[str, np.ndarray]:
        if a >= 2:
            raise KeyboardInterrupt
        return {"x": np.zeros((b - a, 3), np.float32)}

    with pytest.raises(KeyboardInterrupt):
        cached_arrays(root=tmp_path, name="t", key={"a": 1}, count=4, compute=compute, chunk=2)
    assert list(tmp_path.iterdir()) == []


def test_cached_teacher_targets_give_the_live_losses() -> None:
    torch.manual_seed(0)
    teacher = TeacherNet(TeacherConfig(num_classes=4, arch="wide")).eval()
    x = torch.from_numpy(clouds(2, seed=5, fps_sorted=True))
    cfg = DistillConfig(att_points=128)
    idx = anchor_neighbours(x)
    with torch.no_grad():
        live = teacher_targets(teacher.features(x, fps_sorted=True), idx, cfg)
    cached = type(live)(
        features=live.features.half().float(), relations=live.relations.half().float()
    )
    dist = Distiller(teacher.feat_dim, 32, cfg)
    f_s = torch.randn(2, x.shape[1], 32)
    a, b = dist(f_s, live, idx), dist(f_s, cached, idx)
    for key in ("geo", "att"):
        torch.testing.assert_close(a[key], b[key], rtol=2e-3, atol=1e-5)
    assert a["kd"] > 0


def test_random_rotations_are_rotations_with_bounded_tilt() -> None:
    rot = random_rotations(
        64, AugmentConfig(tilt_deg=5.0), generator=torch.Generator().manual_seed(0)
    )
    eye = torch.eye(3).expand(64, 3, 3)
    torch.testing.assert_close(rot @ rot.transpose(1, 2), eye, atol=1e-5, rtol=0)
    z = rot[:, :, 2]  # image of the up axis
    tilt = torch.rad2deg(torch.acos(z[:, 2].clamp(-1, 1)))
    assert tilt.max() <= 5.0 + 1e-3 and tilt.max() > 1.0


def test_kdtree_structure_is_the_exact_one() -> None:
    """Inference's KD-tree neighbourhoods: the torch ones on clouds without near ties, and on
    a crop-like surface the features that exact (float64) distances give, where float32
    cdist's rounding picks other neighbours."""
    net = StudentNet(StudentConfig(out_dim=32, aggregation="max")).eval()
    pts = torch.from_numpy(clouds(2, seed=4, fps_sorted=True))
    with torch.inference_mode():
        torch_st, kd_st = net.structure(pts), net.structure_kdtree(pts)
        for name, ref in torch_st.items():
            got = kd_st[name]
            assert got.shape == ref.shape and got.dtype == ref.dtype, name
            if ref.dtype == torch.int64:
                assert torch.equal(got.sort(-1).values, ref.sort(-1).values), name
            else:
                assert torch.allclose(got.sort(-1).values, ref.sort(-1).values, atol=1e-4)
        # a depth-like surface: a pixel lattice (near ties everywhere, as in a real crop),
        # sampled to 2048 with repeats as a small object's sample is
        rng = np.random.default_rng(5)
        u, v = np.meshgrid(np.linspace(-0.7, 0.7, 30), np.linspace(-0.7, 0.7, 30))
        grid = np.stack([u.ravel(), v.ravel(), 0.3 * u.ravel() + 0.1], 1)
        grid = (grid + rng.normal(scale=1e-6, size=grid.shape)).astype(np.float32)
        crop = grid[np.r_[np.arange(900), rng.integers(0, 900, 2048 - 900)]][None]
        order = fps_order_batch(crop)
        xyz = torch.from_numpy(np.ascontiguousarray(np.take_along_axis(crop, order[..., None], 1)))
        exact = {k: v.float() if v.is_floating_point() else v
                 for k, v in net.structure(xyz.double()).items()}  # fmt: skip
        kd = net(xyz, fps_sorted=True)  # eval, CPU, no gradients: the KD-tree path
        assert torch.equal(kd, net(xyz, fps_sorted=True, structure=net.structure_kdtree(xyz)))
        rounded = net(xyz, fps_sorted=True, structure=net.structure(xyz))  # float32 cdist
        assert (kd - rounded).abs().max() > 1e-5  # its rounding picks other neighbours here
        assert (kd - net(xyz, fps_sorted=True, structure=exact)).abs().max() < 1e-6
