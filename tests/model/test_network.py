"""AffordanceNet.log_probs: the student's output layer folded into the cosine head."""

from __future__ import annotations

import pytest
import torch

from afford_logs.model.network import AffordanceNet, ModelConfig
from tests.model.small_nets import clouds


def _trained_like(head: str, aggregation: str) -> AffordanceNet:
    """A small student whose BatchNorms hold statistics, as a trained one's do."""
    cfg = ModelConfig.default(backbone="student", head=head, dim=64)
    cfg.backbone_config["aggregation"] = aggregation
    torch.manual_seed(0)
    net = AffordanceNet(cfg)
    for m in net.modules():
        if isinstance(m, torch.nn.BatchNorm1d):
            m.running_mean.uniform_(-0.5, 0.5)
            m.running_var.uniform_(0.5, 2.0)
            m.weight.data.uniform_(0.5, 1.5)
            m.bias.data.uniform_(-0.2, 0.2)
    return net.eval()


@pytest.mark.parametrize("aggregation", ["max", "edge"])
def test_folded_cosine_head_gives_forwards_probabilities(aggregation: str) -> None:
    net = _trained_like("cosine", aggregation)
    xyz = torch.from_numpy(clouds(3, 2048, seed=1, fps_sorted=True))
    text = torch.randn(6, 64)
    with torch.inference_mode():
        ref = net(xyz, text, fps_sorted=True)[0].exp()
        got = net.log_probs(xyz, text, fps_sorted=True).exp()
    assert got.shape == ref.shape == (3, 2048, 6)
    assert (got - ref).abs().max().item() < 1e-5
    assert (got.argmax(-1) == ref.argmax(-1)).float().mean().item() > 0.999
    # folded: the backbone's forward (which ends in the output layer) does not run
    net.backbone.forward = lambda *a, **k: pytest.fail("ran the output layer")  # type: ignore[method-assign]
    with torch.inference_mode():
        assert torch.equal(net.log_probs(xyz, text, fps_sorted=True).exp(), got)


def test_log_probs_is_forward_where_nothing_folds() -> None:
    """TPC head, gradients on, or unsorted clouds: forward's own path."""
    xyz = torch.from_numpy(clouds(2, 512, seed=2, fps_sorted=True))
    text = torch.randn(3, 64)
    tpc = _trained_like("tpc", "max")
    with torch.inference_mode():
        assert torch.equal(
            tpc.log_probs(xyz, text, fps_sorted=True), tpc(xyz, text, fps_sorted=True)[0]
        )
    cos = _trained_like("cosine", "max")
    with torch.no_grad():
        unsorted = torch.from_numpy(clouds(2, 512, seed=3))
        assert torch.equal(cos.log_probs(unsorted, text), cos(unsorted, text)[0])
    out = cos.log_probs(xyz, text, fps_sorted=True)  # gradients on
    assert out.requires_grad


def _eval_and_unfolded(
    backbone: torch.nn.Module, xyz: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """(eval-mode features, train-mode layers' features with BatchNorm on its running stats)."""
    with torch.no_grad():
        st = backbone.structure_kdtree(xyz)
        got = backbone.point_features(xyz, st)
        backbone.train()
        for m in backbone.modules():
            if isinstance(m, torch.nn.BatchNorm1d):
                m.eval()  # running statistics, no update
        ref = backbone.point_features(xyz, st)
    return got, ref


@pytest.mark.parametrize("aggregation", ["max", "edge"])
def test_eval_backbone_equals_its_unfolded_layers(aggregation: str) -> None:
    """Eval mode folds BatchNorm into the layers and runs the decoder's first layer before the
    interpolation, on the coarse rows (``_folded_decoder_step``); the train-mode layers with
    every BatchNorm on its running statistics compute the same features."""
    net = _trained_like("cosine", aggregation)
    backbone = net.backbone
    got, ref = _eval_and_unfolded(
        backbone, torch.from_numpy(clouds(3, 2048, seed=4, fps_sorted=True))
    )
    assert got.shape == ref.shape == (3, 2048, 128)
    assert (got - ref).abs().max().item() < 1e-4 * max(1.0, ref.abs().max().item())
    assert not torch.equal(got, torch.zeros_like(got))


def test_eval_decoder_with_several_layers_per_step_equals_its_unfolded_layers() -> None:
    """The layers after a decoder step's first one run folded too (``_RowMLP(first=1)``)."""
    from afford_logs.model.student import StudentConfig, StudentNet

    torch.manual_seed(0)
    net = StudentNet(StudentConfig(out_dim=64, fp=((128, 96), (64, 48)), aggregation="max"))
    for m in net.modules():
        if isinstance(m, torch.nn.BatchNorm1d):
            m.running_mean.uniform_(-0.5, 0.5)
            m.running_var.uniform_(0.5, 2.0)
    net.eval()
    got, ref = _eval_and_unfolded(net, torch.from_numpy(clouds(2, 1024, seed=1, fps_sorted=True)))
    assert got.shape == ref.shape == (2, 1024, 48)
    assert (got - ref).abs().max().item() < 1e-4 * max(1.0, ref.abs().max().item())
