"""Point backbones: ``(B, N, 3)`` normalised points -> ``(B, N, D)`` per-point features.

- ``openad_pn2``: OpenAD's PointNet++ MSG part-segmentation network with a ``Conv1d`` + BN
  output to the text width (1,782,764 weights at D = 512; 1,782,765 with the cosine head's
  ``logit_scale``, the number OpenAD reports).
- ``openkd_student``: the released OpenKD student, the same network with sa3 [256, 512] and
  every fp layer a single 128-wide layer (786,156 weights at D = 512, 786,157 with the head).
- ``teacher``: a PointNet++ SSG part-segmentation network (``TeacherNet``, with its own part
  classifier), pre-trained on the synthetic part task and frozen during distillation.
- ``student``: ours, designed for the CPU. Inputs arrive in FPS order (the data pipeline orders
  each cloud once with a C++ FPS), so every level's centres are a prefix of the previous level
  and need no sampling; one squared-distance matrix per level serves both the kNN grouping
  (top-k along the points) and the feature propagation back (top-3 along the centres).
  Local aggregation is EdgeConv-like, ``max_k MLP([p_j - p_i, f_j, f_i])``, with the first
  linear layer split so that it runs per point before the gather, not per edge.

Every backbone is a ``@dataclass`` config (saved in checkpoints) and an ``nn.Module`` built
from it alone; ``forward(xyz, *, fps_sorted=False)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor, nn

from afford_logs.model.pointnet2 import (
    FeaturePropagation,
    SetAbstraction,
    SetAbstractionMsg,
    index_points,
    knn,
    sample_prefix,
)

# ---------------------------------------------------------------------------------------------
# OpenAD PN2 (MSG) and the OpenKD student


@dataclass
class PN2MsgConfig:
    """PointNet++ MSG part-seg layout as in OpenAD; defaults are OpenAD's ``openad_pn2``."""

    out_dim: int = 512
    sa1_npoint: int = 512
    sa1_radii: tuple[float, ...] = (0.1, 0.2, 0.4)
    sa1_nsamples: tuple[int, ...] = (32, 64, 128)
    sa1_mlps: tuple[tuple[int, ...], ...] = ((32, 32, 64), (64, 64, 128), (64, 96, 128))
    sa2_npoint: int = 128
    sa2_radii: tuple[float, ...] = (0.4, 0.8)
    sa2_nsamples: tuple[int, ...] = (64, 128)
    sa2_mlps: tuple[tuple[int, ...], ...] = ((128, 128, 256), (128, 196, 256))
    sa3_mlp: tuple[int, ...] = (256, 512, 1024)
    fp3_mlp: tuple[int, ...] = (256, 256)
    fp2_mlp: tuple[int, ...] = (256, 128)
    fp1_mlp: tuple[int, ...] = (128, 128)


def openkd_student_config(out_dim: int = 512) -> PN2MsgConfig:
    """Return the released OpenKD student: sa3 [256, 512], fp layers [128]."""
    return PN2MsgConfig(
        out_dim=out_dim, sa3_mlp=(256, 512), fp3_mlp=(128,), fp2_mlp=(128,), fp1_mlp=(128,)
    )


class PN2Msg(nn.Module):
    """PointNet++ MSG segmentation backbone (OpenAD ``openad_pn2`` / OpenKD student)."""

    def __init__(self, cfg: PN2MsgConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.sa1 = SetAbstractionMsg(3, cfg.sa1_radii, cfg.sa1_nsamples, cfg.sa1_mlps)
        c1 = self.sa1.out_channel
        self.sa2 = SetAbstractionMsg(c1, cfg.sa2_radii, cfg.sa2_nsamples, cfg.sa2_mlps)
        c2 = self.sa2.out_channel
        self.sa3 = SetAbstraction(c2, cfg.sa3_mlp, group_all=True)
        c3 = self.sa3.out_channel
        self.fp3 = FeaturePropagation(c3 + c2, cfg.fp3_mlp)
        self.fp2 = FeaturePropagation(self.fp3.out_channel + c1, cfg.fp2_mlp)
        self.fp1 = FeaturePropagation(self.fp2.out_channel + 6, cfg.fp1_mlp)
        self.conv1 = nn.Conv1d(self.fp1.out_channel, cfg.out_dim, 1)
        self.bn1 = nn.BatchNorm1d(cfg.out_dim)
        self.out_dim = cfg.out_dim

    def forward(self, xyz: Tensor, *, fps_sorted: bool = False) -> Tensor:
        l1_xyz = sample_prefix(xyz, self.cfg.sa1_npoint, fps_sorted=fps_sorted)  # (B, 512, 3)
        _, l1 = self.sa1(xyz, xyz, l1_xyz)  # OpenAD feeds xyz as the input "points"
        l2_xyz = sample_prefix(l1_xyz, self.cfg.sa2_npoint, fps_sorted=fps_sorted)
        _, l2 = self.sa2(l1_xyz, l1, l2_xyz)  # (B, 128, C2)
        l3_xyz, l3 = self.sa3(l2_xyz, l2)  # (B, 1, C3)
        l2 = self.fp3(l2_xyz, l3_xyz, l2, l3)
        l1 = self.fp2(l1_xyz, l2_xyz, l1, l2)
        l0 = self.fp1(xyz, l1_xyz, torch.cat([xyz, xyz], dim=-1), l1)  # (B, N, 128)
        out = self.bn1(self.conv1(l0.transpose(1, 2)))  # (B, D, N)
        return out.transpose(1, 2)  # (B, N, D)


# ---------------------------------------------------------------------------------------------
# Teacher: PointNet++ SSG part segmentation


@dataclass
class TeacherConfig:
    """PointNet++ SSG part-segmentation network (reference widths; ball query)."""

    num_classes: int = 8
    sa1_npoint: int = 512
    sa1_radius: float = 0.2
    sa1_nsample: int = 32
    sa1_mlp: tuple[int, ...] = (64, 64, 128)
    sa2_npoint: int = 128
    sa2_radius: float = 0.4
    sa2_nsample: int = 32
    sa2_mlp: tuple[int, ...] = (128, 128, 256)
    sa3_mlp: tuple[int, ...] = (256, 512, 1024)
    fp3_mlp: tuple[int, ...] = (256, 256)
    fp2_mlp: tuple[int, ...] = (256, 128)
    fp1_mlp: tuple[int, ...] = (128, 128, 128)
    dropout: float = 0.5


class TeacherNet(nn.Module):
    """PointNet++ SSG part segmentation; ``forward -> (log_probs (B, N, P), feats (B, N, 128))``.

    ``feats`` (the last fp layer) are what distillation transfers.
    """

    def __init__(self, cfg: TeacherConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.sa1 = SetAbstraction(3, cfg.sa1_mlp, radius=cfg.sa1_radius, nsample=cfg.sa1_nsample)
        self.sa2 = SetAbstraction(
            cfg.sa1_mlp[-1], cfg.sa2_mlp, radius=cfg.sa2_radius, nsample=cfg.sa2_nsample
        )
        self.sa3 = SetAbstraction(cfg.sa2_mlp[-1], cfg.sa3_mlp, group_all=True)
        self.fp3 = FeaturePropagation(cfg.sa3_mlp[-1] + cfg.sa2_mlp[-1], cfg.fp3_mlp)
        self.fp2 = FeaturePropagation(cfg.fp3_mlp[-1] + cfg.sa1_mlp[-1], cfg.fp2_mlp)
        self.fp1 = FeaturePropagation(cfg.fp2_mlp[-1] + 6, cfg.fp1_mlp)
        self.feat_dim = cfg.fp1_mlp[-1]
        self.head = nn.Sequential(
            nn.Conv1d(self.feat_dim, 128, 1),
            nn.BatchNorm1d(128),
            nn.ReLU(inplace=True),
            nn.Dropout(cfg.dropout),
            nn.Conv1d(128, cfg.num_classes, 1),
        )

    def features(self, xyz: Tensor, *, fps_sorted: bool = False) -> Tensor:
        """Return the (B, N, 128) per-point features of the last fp layer."""
        l1_xyz = sample_prefix(xyz, self.cfg.sa1_npoint, fps_sorted=fps_sorted)
        _, l1 = self.sa1(xyz, xyz, l1_xyz)
        l2_xyz = sample_prefix(l1_xyz, self.cfg.sa2_npoint, fps_sorted=fps_sorted)
        _, l2 = self.sa2(l1_xyz, l1, l2_xyz)
        l3_xyz, l3 = self.sa3(l2_xyz, l2)
        l2 = self.fp3(l2_xyz, l3_xyz, l2, l3)
        l1 = self.fp2(l1_xyz, l2_xyz, l1, l2)
        return self.fp1(xyz, l1_xyz, torch.cat([xyz, xyz], dim=-1), l1)  # (B, N, 128)

    def forward(self, xyz: Tensor, *, fps_sorted: bool = False) -> tuple[Tensor, Tensor]:
        feats = self.features(xyz, fps_sorted=fps_sorted)
        logits = self.head(feats.transpose(1, 2)).transpose(1, 2)  # (B, N, P)
        return torch.log_softmax(logits, dim=-1), feats


# ---------------------------------------------------------------------------------------------
# Student (ours): CPU-first


class _RowMLP(nn.Module):
    """Channels-last shared MLP: Linear + BN + ReLU per width, on (..., C)."""

    def __init__(self, in_ch: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        self.linears = nn.ModuleList()
        self.norms = nn.ModuleList()
        for w in widths:
            self.linears.append(nn.Linear(in_ch, w, bias=False))
            self.norms.append(nn.BatchNorm1d(w))
            in_ch = w
        self.out_channel = in_ch

    def forward(self, x: Tensor) -> Tensor:
        shape = x.shape[:-1]
        h = x.reshape(-1, x.shape[-1])
        for lin, bn in zip(self.linears, self.norms, strict=True):
            if self.training:
                h = torch.relu(bn(lin(h)))
            else:  # BN folded into the linear layer: one matmul + bias per layer
                assert isinstance(bn, nn.BatchNorm1d) and isinstance(lin, nn.Linear)
                scale, shift = _bn_affine(bn)
                h = torch.addmm(shift, h, (lin.weight * scale[:, None]).T).relu_()
        return h.reshape(*shape, h.shape[-1])


def _bn_affine(bn: nn.BatchNorm1d) -> tuple[Tensor, Tensor]:
    """Return (scale, shift) of an eval-mode BatchNorm: ``bn(x) = x * scale + shift``."""
    assert bn.running_var is not None and bn.running_mean is not None
    scale = torch.rsqrt(bn.running_var + bn.eps)
    if bn.weight is not None:
        scale = scale * bn.weight
    shift = -bn.running_mean * scale
    if bn.bias is not None:
        shift = shift + bn.bias
    return scale, shift


class EdgeAggregation(nn.Module):
    """``MLP(max_k relu(BN(W [p_j - p_i, f_j, f_i])))`` over the kNN of each centre.

    The edge layer ``W [dp, f_j, f_i] = W_p dp + (W_n f)_j + (W_c f)_i`` is computed per point
    and gathered, so no matmul runs per edge except the 3-wide ``W_p dp``; the deeper layers
    (``widths[1:]``) run per centre after the max (as in PointNeXt's reduction), 16-32x fewer
    rows than a PointNet++ MLP before the pooling.
    """

    def __init__(self, in_ch: int, widths: tuple[int, ...]) -> None:
        super().__init__()
        h = widths[0]
        self.w_nbr = nn.Linear(in_ch, h, bias=False)
        self.w_ctr = nn.Linear(in_ch, h, bias=False)
        self.w_pos = nn.Linear(3, h, bias=False)
        self.bn0 = nn.BatchNorm1d(h)
        self.rest = _RowMLP(h, widths[1:]) if len(widths) > 1 else None
        self.out_channel = widths[-1]

    def forward(self, xyz: Tensor, feats: Tensor, n_centres: int, idx: Tensor) -> Tensor:
        """``xyz`` (B, N, 3), ``feats`` (B, N, C), ``idx`` (B, S, K) into N -> (B, S, C')."""
        ctr_xyz = xyz[:, :n_centres]  # (B, S, 3), centres are a prefix (FPS order)
        dp = index_points(xyz, idx) - ctr_xyz.unsqueeze(2)  # (B, S, K, 3)
        if self.training:
            h = index_points(self.w_nbr(feats), idx)  # (B, S, K, H)
            h = h + self.w_ctr(feats[:, :n_centres]).unsqueeze(2) + self.w_pos(dp)
            b, s, k, c = h.shape
            h = torch.relu(self.bn0(h.reshape(-1, c))).reshape(b, s, k, c).amax(dim=2)
        else:  # BN folded into the three first-layer weights; the shift rides on the centre term
            scale, shift = _bn_affine(self.bn0)
            h = index_points(feats @ (self.w_nbr.weight * scale[:, None]).T, idx)
            ctr = torch.addmm(
                shift,
                feats[:, :n_centres].reshape(-1, feats.shape[-1]),
                (self.w_ctr.weight * scale[:, None]).T,
            )
            h = h + ctr.reshape(*ctr_xyz.shape[:2], 1, -1)
            # relu and max commute, and the BN scale is already inside the weights
            h = h.add_(dp @ (self.w_pos.weight * scale[:, None]).T).amax(dim=2).relu_()
        if self.rest is not None:
            h = self.rest(h)  # (B, S, C') per centre
        return h


@dataclass
class StudentConfig:
    """Our CPU student. ``levels``: (centres, neighbours, MLP widths) per abstraction level;
    ``fp``: widths of the decoder steps, deepest first; ``out_dim`` follows the text encoder."""

    out_dim: int = 384
    stem: tuple[int, ...] = (32,)
    levels: tuple[tuple[int, int, tuple[int, ...]], ...] = (
        (512, 16, (128, 128)),
        (128, 32, (256, 256)),
    )
    fp: tuple[tuple[int, ...], ...] = ((128,), (128,))
    use_global: bool = True


class StudentNet(nn.Module):
    """Our CPU-first point backbone (see the module docstring)."""

    def __init__(self, cfg: StudentConfig) -> None:
        super().__init__()
        if len(cfg.fp) != len(cfg.levels):
            raise ValueError("StudentConfig.fp needs one entry per level")
        self.cfg = cfg
        self.stem = _RowMLP(3, tuple(cfg.stem))
        widths = [self.stem.out_channel]
        self.levels = nn.ModuleList()
        for _, _, mlp in cfg.levels:
            agg = EdgeAggregation(widths[-1], tuple(mlp))
            self.levels.append(agg)
            widths.append(agg.out_channel)
        self.fps = nn.ModuleList()
        up = widths[-1]
        for i, mlp in enumerate(cfg.fp):
            skip = widths[-2 - i]
            extra = widths[-1] if (cfg.use_global and i == 0) else 0
            m = _RowMLP(up + skip + extra, tuple(mlp))
            self.fps.append(m)
            up = m.out_channel
        self.out = nn.Linear(up, cfg.out_dim)
        self.out_bn = nn.BatchNorm1d(cfg.out_dim)
        self.out_dim = cfg.out_dim

    def forward(self, xyz: Tensor, *, fps_sorted: bool = False) -> Tensor:
        if not fps_sorted:
            from afford_logs.model.pointnet2 import farthest_point_sample

            n_first = min(self.cfg.levels[0][0], xyz.shape[1])
            first = farthest_point_sample(xyz, n_first)  # (B, S)
            rest_mask = torch.ones(xyz.shape[:2], dtype=torch.bool, device=xyz.device)
            rest_mask.scatter_(1, first, False)
            rest = rest_mask.nonzero()[:, 1].reshape(xyz.shape[0], -1)
            order = torch.cat([first, rest], dim=1)
            inverse = torch.argsort(order, dim=1)
            feats = self._forward_sorted(index_points(xyz, order))
            return index_points(feats, inverse)
        return self._forward_sorted(xyz)

    def _forward_sorted(self, xyz: Tensor) -> Tensor:
        b, n, _ = xyz.shape
        level_xyz = [xyz]
        level_feats = [self.stem(xyz)]  # (B, N, C0)
        for (npoint, k, _), agg in zip(self.cfg.levels, self.levels, strict=True):
            src_xyz = level_xyz[-1]
            s = min(npoint, src_xyz.shape[1])
            d = torch.cdist(src_xyz[:, :s], src_xyz)  # (B, S, N_l) Euclidean
            idx = knn(d, k)  # (B, S, K)
            level_feats.append(agg(src_xyz, level_feats[-1], s, idx))
            level_xyz.append(src_xyz[:, :s])
        up = level_feats[-1]
        if self.cfg.use_global:
            glob = up.amax(dim=1, keepdim=True)  # (B, 1, C)
        for i, mlp in enumerate(self.fps):
            lvl = len(self.cfg.levels) - i  # up lives on level_xyz[lvl]
            # targets x centres, contiguous: top-k along the last dim is ~2x faster than on
            # the transposed grouping matrix
            d = torch.cdist(level_xyz[lvl - 1], level_xyz[lvl])  # (B, N_{l-1}, S_l)
            kk = min(3, d.shape[-1])
            dd, idx = torch.topk(d, kk, dim=-1, largest=False)  # (B, N, 3)
            w = 1.0 / (dd * dd + 1e-8)  # inverse squared distance, as PointNet++
            w = w / w.sum(-1, keepdim=True)
            interp = (index_points(up, idx) * w.unsqueeze(-1)).sum(2)  # (B, N_{l-1}, C)
            parts = [interp, level_feats[lvl - 1]]
            if self.cfg.use_global and i == 0:
                parts.append(glob.expand(-1, interp.shape[1], -1))
            up = mlp(torch.cat(parts, dim=-1))
        flat = up.reshape(b * n, -1)
        if self.training:
            out = self.out_bn(self.out(flat))
        else:
            scale, shift = _bn_affine(self.out_bn)
            out = torch.addmm(
                self.out.bias * scale + shift, flat, (self.out.weight * scale[:, None]).T
            )
        return out.reshape(b, n, -1)  # (B, N, D)


# ---------------------------------------------------------------------------------------------
# Registry (a plain dict, names as on the command line)

BACKBONES: tuple[str, ...] = ("student", "openad_pn2", "openkd_student")


def backbone_config(name: str, *, out_dim: int) -> Any:
    """Return the default config of backbone ``name`` with point-feature width ``out_dim``."""
    if name == "student":
        return StudentConfig(out_dim=out_dim)
    if name == "openad_pn2":
        return PN2MsgConfig(out_dim=out_dim)
    if name == "openkd_student":
        return openkd_student_config(out_dim)
    raise ValueError(f"unknown backbone {name!r}: use one of {', '.join(BACKBONES)}")


def _tuples(value: Any) -> Any:
    """JSON/pickle round trips turn tuples into lists; turn them back (recursively)."""
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    return value


def config_from_dict(name: str, data: dict[str, Any]) -> Any:
    """Rebuild a backbone config from ``asdict`` output (as stored in a checkpoint)."""
    cls = {
        "student": StudentConfig,
        "openad_pn2": PN2MsgConfig,
        "openkd_student": PN2MsgConfig,
        "teacher": TeacherConfig,
    }.get(name)
    if cls is None:
        raise ValueError(f"unknown backbone {name!r}")
    return cls(**{k: _tuples(v) for k, v in data.items()})


def build_backbone(name: str, cfg: Any) -> nn.Module:
    """Build backbone ``name`` from its config."""
    if name == "student":
        return StudentNet(cfg)
    if name in ("openad_pn2", "openkd_student"):
        return PN2Msg(cfg)
    if name == "teacher":
        return TeacherNet(cfg)
    raise ValueError(f"unknown backbone {name!r}: use one of {', '.join(BACKBONES)}")


def count_parameters(module: nn.Module) -> int:
    """Return the number of trainable weights of ``module``."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


__all__ = [
    "BACKBONES",
    "PN2Msg",
    "PN2MsgConfig",
    "StudentConfig",
    "StudentNet",
    "TeacherConfig",
    "TeacherNet",
    "backbone_config",
    "build_backbone",
    "config_from_dict",
    "count_parameters",
    "openkd_student_config",
]
