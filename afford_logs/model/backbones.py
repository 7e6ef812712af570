"""Point backbones: ``(B, N, 3)`` normalised points -> ``(B, N, D)`` per-point features.

- ``openad_pn2``: OpenAD's PointNet++ MSG part-segmentation network with a ``Conv1d`` + BN
  output to the text width (1,782,764 weights at D = 512; 1,782,765 with the cosine head's
  ``logit_scale``, the number OpenAD reports).
- ``openkd_student``: the released OpenKD student, the same network with sa3 [256, 512] and
  every fp layer a single 128-wide layer (786,156 weights at D = 512, 786,157 with the head).
- ``teacher``: a part-segmentation network (``TeacherNet``, with its own part classifier),
  pre-trained on the synthetic part task and frozen during distillation: PointNet++ SSG
  (``arch="pn2_ssg"``, the reference network) or a wide version of our student
  (``arch="wide"``, 3 levels, 4x cheaper to train on a CPU).
- ``student``: ours, designed for the CPU (:mod:`afford_logs.model.student`).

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
    interpolation_weights,
    sample_prefix,
)
from afford_logs.model.student import (
    StudentConfig,
    StudentNet,
    check_structure,
    pair_of,
    scales_of,
)


def _fp_structure(xyz: Tensor, l1_xyz: Tensor, l2_xyz: Tensor) -> dict[str, Tensor]:
    """The 3-NN interpolations of both fp steps of a two-level backbone, keyed for pair_of.

    ``fp2``: the (B, N1, 3) ``l1_xyz`` from the ``l2_xyz`` points; ``fp1``: the (B, N, 3)
    ``xyz`` from ``l1_xyz``. The clouds are FPS-ordered, so each level is a prefix.
    """
    fp2_idx, fp2_w = interpolation_weights(l1_xyz, l2_xyz)
    fp1_idx, fp1_w = interpolation_weights(xyz, l1_xyz)
    return {"fp2.idx": fp2_idx, "fp2.w": fp2_w, "fp1.idx": fp1_idx, "fp1.w": fp1_w}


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

    def structure(self, xyz: Tensor) -> dict[str, Tensor]:
        """Neighbourhoods of FPS-ordered clouds (B, N, 3): what the forward pass would compute.

        Ball queries of both MSG levels (one index tensor per radius) and the 3-NN
        interpolation of both fp steps; pass it back as ``forward(..., structure=)``.
        """
        l1_xyz = xyz[:, : self.cfg.sa1_npoint]
        l2_xyz = l1_xyz[:, : self.cfg.sa2_npoint]
        out = {f"sa1.{i}": t for i, t in enumerate(self.sa1.neighbours(xyz, l1_xyz))}
        out.update({f"sa2.{i}": t for i, t in enumerate(self.sa2.neighbours(l1_xyz, l2_xyz))})
        return out | _fp_structure(xyz, l1_xyz, l2_xyz)

    def forward(
        self, xyz: Tensor, *, fps_sorted: bool = False, structure: dict[str, Tensor] | None = None
    ) -> Tensor:
        """``structure``: :meth:`structure` of the same (FPS-ordered) clouds, or None."""
        st = check_structure(structure, fps_sorted)
        l1_xyz = sample_prefix(xyz, self.cfg.sa1_npoint, fps_sorted=fps_sorted)  # (B, 512, 3)
        # OpenAD feeds xyz as the input "points"
        _, l1 = self.sa1(xyz, xyz, l1_xyz, idx=scales_of(st, "sa1", len(self.sa1.radii)))
        l2_xyz = sample_prefix(l1_xyz, self.cfg.sa2_npoint, fps_sorted=fps_sorted)
        _, l2 = self.sa2(l1_xyz, l1, l2_xyz, idx=scales_of(st, "sa2", len(self.sa2.radii)))
        l3_xyz, l3 = self.sa3(l2_xyz, l2)  # (B, 1, C3)
        l2 = self.fp3(l2_xyz, l3_xyz, l2, l3)
        l1 = self.fp2(l1_xyz, l2_xyz, l1, l2, interp=pair_of(st, "fp2"))
        # (B, N, 128)
        l0 = self.fp1(xyz, l1_xyz, torch.cat([xyz, xyz], dim=-1), l1, interp=pair_of(st, "fp1"))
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
    arch: str = "pn2_ssg"
    feat_dim: int = 128

    def wide(self) -> StudentConfig:
        """The backbone of ``arch="wide"``: our student, wider, one level deeper."""
        return StudentConfig(
            out_dim=self.feat_dim,
            stem=(64,),
            levels=((512, 16, (128, 128)), (128, 24, (256, 256)), (32, 16, (512, 512))),
            fp=((256,), (256,), (128,)),
            aggregation="max",
        )


TEACHER_ARCHS: tuple[str, ...] = ("pn2_ssg", "wide")


class TeacherNet(nn.Module):
    """PointNet++ SSG part segmentation; ``forward -> (log_probs (B, N, P), feats (B, N, 128))``.

    ``feats`` (the last fp layer) are what distillation transfers.
    """

    def __init__(self, cfg: TeacherConfig) -> None:
        super().__init__()
        if cfg.arch not in TEACHER_ARCHS:
            raise ValueError(f"unknown teacher arch {cfg.arch!r}: use one of {TEACHER_ARCHS}")
        self.cfg = cfg
        self.wide = StudentNet(cfg.wide()) if cfg.arch == "wide" else None
        if self.wide is not None:
            self.feat_dim = cfg.feat_dim
            self.head = self._head(self.feat_dim, cfg)
            return
        self.sa1 = SetAbstraction(3, cfg.sa1_mlp, radius=cfg.sa1_radius, nsample=cfg.sa1_nsample)
        self.sa2 = SetAbstraction(
            cfg.sa1_mlp[-1], cfg.sa2_mlp, radius=cfg.sa2_radius, nsample=cfg.sa2_nsample
        )
        self.sa3 = SetAbstraction(cfg.sa2_mlp[-1], cfg.sa3_mlp, group_all=True)
        self.fp3 = FeaturePropagation(cfg.sa3_mlp[-1] + cfg.sa2_mlp[-1], cfg.fp3_mlp)
        self.fp2 = FeaturePropagation(cfg.fp3_mlp[-1] + cfg.sa1_mlp[-1], cfg.fp2_mlp)
        self.fp1 = FeaturePropagation(cfg.fp2_mlp[-1] + 6, cfg.fp1_mlp)
        self.feat_dim = cfg.fp1_mlp[-1]
        self.head = self._head(self.feat_dim, cfg)

    @staticmethod
    def _head(feat_dim: int, cfg: TeacherConfig) -> nn.Sequential:
        return nn.Sequential(
            nn.Conv1d(feat_dim, 128, 1),
            nn.BatchNorm1d(128),
            nn.ReLU(inplace=True),
            nn.Dropout(cfg.dropout),
            nn.Conv1d(128, cfg.num_classes, 1),
        )

    def structure(self, xyz: Tensor) -> dict[str, Tensor]:
        """Neighbourhoods of FPS-ordered clouds (B, N, 3), as :meth:`PN2Msg.structure`."""
        if self.wide is not None:
            return self.wide.structure(xyz)
        l1_xyz = xyz[:, : self.cfg.sa1_npoint]
        l2_xyz = l1_xyz[:, : self.cfg.sa2_npoint]
        out = {
            "sa1.0": self.sa1.neighbours(xyz, l1_xyz),
            "sa2.0": self.sa2.neighbours(l1_xyz, l2_xyz),
        }
        return out | _fp_structure(xyz, l1_xyz, l2_xyz)

    def features(
        self, xyz: Tensor, *, fps_sorted: bool = False, structure: dict[str, Tensor] | None = None
    ) -> Tensor:
        """Return the (B, N, 128) per-point features of the last fp layer."""
        if self.wide is not None:
            return self.wide(xyz, fps_sorted=fps_sorted, structure=structure)  # type: ignore[no-any-return]
        st = check_structure(structure, fps_sorted)
        l1_xyz = sample_prefix(xyz, self.cfg.sa1_npoint, fps_sorted=fps_sorted)
        _, l1 = self.sa1(xyz, xyz, l1_xyz, idx=None if st is None else st["sa1.0"])
        l2_xyz = sample_prefix(l1_xyz, self.cfg.sa2_npoint, fps_sorted=fps_sorted)
        _, l2 = self.sa2(l1_xyz, l1, l2_xyz, idx=None if st is None else st["sa2.0"])
        l3_xyz, l3 = self.sa3(l2_xyz, l2)
        l2 = self.fp3(l2_xyz, l3_xyz, l2, l3)
        l1 = self.fp2(l1_xyz, l2_xyz, l1, l2, interp=pair_of(st, "fp2"))
        # (B, N, 128)
        return self.fp1(xyz, l1_xyz, torch.cat([xyz, xyz], dim=-1), l1, interp=pair_of(st, "fp1"))

    def forward(
        self, xyz: Tensor, *, fps_sorted: bool = False, structure: dict[str, Tensor] | None = None
    ) -> tuple[Tensor, Tensor]:
        feats = self.features(xyz, fps_sorted=fps_sorted, structure=structure)
        logits = self.head(feats.transpose(1, 2)).transpose(1, 2)  # (B, N, P)
        return torch.log_softmax(logits, dim=-1), feats


# ---------------------------------------------------------------------------------------------
# Registry (a plain dict, names as on the command line)

BACKBONES: tuple[str, ...] = ("student", "openad_pn2", "openkd_student")


def backbone_config(name: str, *, out_dim: int) -> Any:
    """Return the default config of backbone ``name`` with point-feature width ``out_dim``."""
    if name == "student":
        # new students use the max aggregation; the dataclass default stays "edge" so that
        # checkpoints written before the field existed rebuild as they were trained
        return StudentConfig(out_dim=out_dim, aggregation="max")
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
