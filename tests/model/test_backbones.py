"""PointNet++ ops, backbones (parameter counts, shapes, FPS-order equivalence) and heads."""

from __future__ import annotations

import math

import fpsample
import numpy as np
import pytest
import torch
from small_nets import clouds

from afford_logs.model.backbones import (
    PN2Msg,
    PN2MsgConfig,
    StudentConfig,
    StudentNet,
    TeacherConfig,
    TeacherNet,
    count_parameters,
    openkd_student_config,
)
from afford_logs.model.heads import CosineHead, TPCHead, TPCLiteralHead
from afford_logs.model.network import AffordanceNet, ModelConfig
from afford_logs.model.pointnet2 import ball_query, farthest_point_sample, square_distance
from afford_logs.model.sampling import fps_order_batch


def test_openad_pn2_has_openads_parameter_count() -> None:
    net = AffordanceNet(ModelConfig.default(backbone="openad_pn2", dim=512))
    assert count_parameters(net) == 1_782_765  # OpenAD's number: backbone + logit_scale


def test_openkd_student_parameter_count() -> None:
    # sa3 [256, 512], fp3/fp2/fp1 [128] each, conv 128 -> 512 + BN, plus logit_scale
    net = AffordanceNet(ModelConfig.default(backbone="openkd_student", dim=512))
    assert count_parameters(net) == 786_157
    assert count_parameters(PN2Msg(openkd_student_config(512))) == 786_156


@pytest.mark.parametrize("cfg", [PN2MsgConfig(out_dim=32), openkd_student_config(32)])
def test_faithful_backbones_forward_small(cfg: PN2MsgConfig) -> None:
    net = PN2Msg(cfg).eval()
    x = torch.from_numpy(clouds(2, 160))
    with torch.inference_mode():
        out = net(x)
    assert out.shape == (2, 160, 32) and torch.isfinite(out).all()


def test_teacher_forward_shapes() -> None:
    net = TeacherNet(TeacherConfig(num_classes=7, sa1_npoint=64, sa2_npoint=16)).eval()
    with torch.inference_mode():
        log_probs, feats = net(torch.from_numpy(clouds(2, 256)))
    assert log_probs.shape == (2, 256, 7) and feats.shape == (2, 256, 128)
    assert torch.allclose(log_probs.exp().sum(-1), torch.ones(2, 256), atol=1e-4)


@pytest.mark.parametrize("num_labels", [1, 3, 19])
def test_student_forward_shapes_any_number_of_labels(num_labels: int) -> None:
    net = AffordanceNet(ModelConfig.default(backbone="student", dim=384)).eval()
    text = torch.nn.functional.normalize(torch.randn(num_labels, 384), dim=-1)
    with torch.inference_mode():
        log_probs, feats = net(torch.from_numpy(clouds(2, 2048)), text)
    assert log_probs.shape == (2, 2048, num_labels) and feats.shape == (2, 2048, 384)
    assert torch.allclose(log_probs.exp().sum(-1), torch.ones(2, 2048), atol=1e-4)


def test_student_fps_order_equals_torch_fps() -> None:
    """Ordering clouds with C++ FPS gives the same features as sampling in torch."""
    pts = clouds(3, 2048, seed=1)
    net = StudentNet(StudentConfig(out_dim=64)).eval()
    order = fps_order_batch(pts)
    sorted_pts = np.take_along_axis(pts, order[..., None], axis=1)
    with torch.inference_mode():
        direct = net(torch.from_numpy(pts))  # torch FPS inside
        fast = net(torch.from_numpy(sorted_pts), fps_sorted=True).numpy()
    back = np.empty_like(fast)
    np.put_along_axis(back, order[..., None], fast, axis=1)
    np.testing.assert_allclose(direct.numpy(), back, atol=1e-5)


def test_torch_fps_matches_fpsample_and_prefix_property() -> None:
    pts = clouds(2, 1024, seed=2)
    idx = farthest_point_sample(torch.from_numpy(pts), 256).numpy()
    for b in range(2):
        ref = np.asarray(fpsample.fps_sampling(pts[b], 256, start_idx=0))
        assert (idx[b] == ref).all()
        assert (ref[:64] == np.asarray(fpsample.fps_sampling(pts[b], 64, start_idx=0))).all()


def test_ball_query_matches_brute_force() -> None:
    pts = torch.from_numpy(clouds(2, 300, seed=3))
    centres = pts[:, :20]
    idx = ball_query(square_distance(centres, pts), 0.3, 16).numpy()
    d = np.linalg.norm(pts.numpy()[:, None] - centres.numpy()[:, :, None], axis=-1)  # (B, S, N)
    for b in range(2):
        for s in range(20):
            inside = np.flatnonzero(d[b, s] <= 0.3)
            want = inside[:16]
            got = idx[b, s]
            assert (got[: len(want)] == want).all()
            assert (got[len(want) :] == want[0]).all()  # padding repeats the first


def test_heads() -> None:
    feats = torch.randn(2, 50, 8)
    text = torch.randn(4, 8)
    cos_head, tpc_head = CosineHead(), TPCHead()
    assert math.isclose(cos_head.logit_scale.item(), math.log(1 / 0.07), rel_tol=1e-6)
    out = cos_head(feats, text)
    cos = torch.nn.functional.cosine_similarity(feats[:, :, None], text[None, None], dim=-1)
    assert torch.allclose(out, torch.log_softmax(math.log(1 / 0.07) * cos, dim=-1), atol=1e-5)
    tpc = tpc_head(feats, text)
    assert tpc.shape == (2, 50, 4)
    assert torch.allclose(tpc.exp().sum(-1), torch.ones(2, 50), atol=1e-5)


def test_fps_order_is_a_permutation_with_few_distinct_points() -> None:
    from afford_logs.model.sampling import fps_order

    rng = np.random.default_rng(0)
    distinct = rng.normal(size=(100, 3)).astype(np.float32)
    pts = distinct[rng.integers(0, 100, 2048)]  # 2048 rows, at most 100 distinct points
    order = fps_order(pts)
    assert sorted(order.tolist()) == list(range(2048))
    # the first rows cover every distinct point before any repeats
    n_distinct = len(np.unique(pts, axis=0))
    assert len(np.unique(pts[order[:n_distinct]], axis=0)) == n_distinct
    assert fps_order_batch(np.stack([pts, pts])).shape == (2, 2048)


def test_tpc_literal_head_is_the_papers_formula() -> None:
    """T^_i = sum_j sigma(w_ij P_j) / sum_j w_ij, against the (B, L, N, D) tensor built whole."""
    torch.manual_seed(0)
    feats, text = torch.randn(2, 50, 8), torch.randn(3, 8)
    head = TPCLiteralHead()
    t = torch.nn.functional.normalize(text, dim=-1)
    w = torch.sigmoid(torch.einsum("bnd,ld->bln", feats, t))  # (B, L, N)
    t_hat = torch.sigmoid(w[..., None] * feats[:, None]).sum(2) / w.sum(-1, keepdim=True)
    cos = torch.nn.functional.normalize(feats, dim=-1) @ torch.nn.functional.normalize(
        t_hat, dim=-1
    ).transpose(1, 2)
    expected = torch.log_softmax(head.logit_scale * cos, dim=-1)
    torch.testing.assert_close(head(feats, text), expected)
    # and it is not the weighted-mean reading of the default head
    assert not torch.allclose(head(feats, text), TPCHead()(feats, text), atol=1e-3)


def test_gather_max_without_gradients_equals_embedding_bags_max() -> None:
    """Inference's gathers and running maximum give exactly training's embedding_bag max."""
    from afford_logs.model.student import gather_max

    gen = torch.Generator().manual_seed(0)
    feats = torch.randn(3, 200, 8, generator=gen)
    idx = torch.randint(0, 200, (3, 50, 16), generator=gen)
    with torch.no_grad():
        fast = gather_max(feats, idx)
    trained = gather_max(feats.clone().requires_grad_(True), idx)
    rows = torch.stack([feats[b][idx[b]].amax(dim=1) for b in range(3)])  # by hand
    assert torch.equal(fast, trained.detach()) and torch.equal(fast, rows)
    assert trained.requires_grad and not fast.requires_grad
