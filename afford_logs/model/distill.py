"""Knowledge distillation (OpenKD): geometry and attention transfer, and the point loss.

Teacher and student see the same FPS-ordered cloud ``xyz`` (B, N, 3); the teacher's
per-point features ``f_t`` (B, N, Ct) are computed without gradients (the teacher is frozen),
the student's ``f_s`` (B, N, Cs) with.

- geometry transfer: anchors are the FPS sample of ratio r = 0.25 (the first N/4 rows of an
  FPS-ordered cloud); for each anchor a, the relation ``R^a = mean_k [(p_k - p_a) ++ (F_k -
  F_a)]`` over its K = 12 nearest other points; MSE between the teacher's and the student's
  relations. The coordinate half of the relation is the same for both networks (same cloud),
  so only the feature half is computed (the paper's loss, up to the constant factor
  C / (C + 3) of averaging over 3 more zero columns). The teacher (128-d) and student (384-d
  with MiniLM) widths differ, so the student features go through a linear projection to the
  teacher width first (trained with the student).
- attention transfer: multi-head self-attention (12 heads x 64) over the teacher features,
  output projected to the student width, MSE against the student features; the attention
  projector is trained with the student. Attention runs over the first ``att_points`` FPS
  anchors (128 of 2048 points by default, an FPS sample that still covers the shape): over
  512 anchors the projector alone costs more than the student's training step on a CPU
  (benchmarks/bench_model.py), over all 2048 points 16x more again.

The teacher is frozen, so what the losses need of it (:class:`TeacherTargets`: its features
at the attention anchors and its relations at the geometry anchors) is a function of the
cloud alone: training computes it once per cloud and caches it (float16), and a distilled
step then runs no teacher at all.

Total: ``L = L_point + w_att L_att + w_geo L_geo`` with OpenKD's 0.9 and 0.7 by default.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor, nn

from afford_logs.labels import IGNORE_INDEX
from afford_logs.model.parallel import DistContext, all_reduce_sum
from afford_logs.model.pointnet2 import flat_rows, square_distance


@dataclass
class DistillConfig:
    """Weights and sizes of the distillation losses."""

    w_att: float = 0.9
    w_geo: float = 0.7
    anchor_ratio: float = 0.25
    k: int = 12
    heads: int = 12
    head_dim: int = 64
    att_points: int | None = 128


def point_loss(log_probs: Tensor, target: Tensor, weight: Tensor | None = None) -> Tensor:
    """Weighted NLL over points: ``log_probs`` (B, N, L), ``target`` (B, N) with IGNORE_INDEX."""
    return F.nll_loss(
        log_probs.reshape(-1, log_probs.shape[-1]),
        target.reshape(-1),
        weight=weight,
        ignore_index=IGNORE_INDEX,
    )


def anchor_neighbours(xyz: Tensor, *, ratio: float = 0.25, k: int = 12) -> Tensor:
    """Return (B, A, K) indices of each FPS anchor's K nearest other points.

    The anchors are the first ``A = round(ratio * N)`` rows of FPS-ordered clouds (B, N, 3).
    Like every neighbourhood, it is cacheable per cloud (:mod:`afford_logs.model.structure`).
    """
    n = xyz.shape[1]
    n_anchor = max(1, round(ratio * n))
    d = square_distance(xyz[:, :n_anchor], xyz)  # (B, A, N)
    kk = min(k + 1, n)
    idx = torch.topk(d, kk, dim=-1, largest=False, sorted=True).indices  # (B, A, K+1)
    return idx[..., 1:] if kk > 1 else idx  # drop the anchor itself


def relations(feats: Tensor, idx: Tensor) -> Tensor:
    """Return (B, A, C): ``mean_k (F_k - F_a)`` over each anchor's neighbours ``idx`` (B, A, K).

    The paper's relation is ``mean_k [(p_k - p_a) ++ (F_k - F_a)]``; the coordinate half is
    the same for teacher and student (same cloud), so it is zero in their difference and left
    out.
    """
    b, n, c = feats.shape
    n_anchor, k = idx.shape[1], idx.shape[2]
    # one gather-and-mean kernel, no (B, A, K, C) tensor
    mean = F.embedding_bag(flat_rows(idx, n).reshape(-1, k), feats.reshape(b * n, c), mode="mean")
    return mean.reshape(b, n_anchor, c) - feats[:, :n_anchor]


@dataclass(frozen=True, eq=False)
class TeacherTargets:
    """What distillation needs of a frozen teacher, per cloud (cacheable, float16 on disk).

    ``features`` (B, M, Ct): teacher features at the first M = ``att_points`` anchors;
    ``relations`` (B, A, Ct): :func:`relations` of the teacher features at every anchor.
    """

    features: Tensor
    relations: Tensor


def teacher_targets(f_teacher: Tensor, anchor_idx: Tensor, cfg: DistillConfig) -> TeacherTargets:
    """Reduce teacher features (B, N, Ct) to the :class:`TeacherTargets` the losses use."""
    m = f_teacher.shape[1] if cfg.att_points is None else min(cfg.att_points, f_teacher.shape[1])
    f_teacher = f_teacher.detach()
    return TeacherTargets(features=f_teacher[:, :m], relations=relations(f_teacher, anchor_idx))


def teacher_target_arrays(
    teacher: nn.Module, points: NDArray[np.float32], start: int, stop: int, cfg: DistillConfig
) -> dict[str, NDArray[Any]]:
    """Anchor neighbours and :class:`TeacherTargets` of FPS-ordered ``points[start:stop]``, as
    compact numpy arrays for the cache (indices int16, teacher values float16)."""
    xyz = torch.from_numpy(np.ascontiguousarray(points[start:stop]))
    with torch.no_grad():
        idx = anchor_neighbours(xyz, ratio=cfg.anchor_ratio, k=cfg.k)
        t = teacher_targets(teacher.features(xyz, fps_sorted=True), idx, cfg)
    small = np.int16 if points.shape[1] <= np.iinfo(np.int16).max else np.int32
    return {
        "anchor_idx": idx.numpy().astype(small),
        "t_features": t.features.numpy().astype(np.float16),
        "t_relations": t.relations.numpy().astype(np.float16),
    }


class AttentionTransfer(nn.Module):
    """MHSA projector over teacher features -> student width (trained with the student)."""

    def __init__(
        self, teacher_dim: int, student_dim: int, *, heads: int = 12, head_dim: int = 64
    ) -> None:
        super().__init__()
        self.heads, self.head_dim = heads, head_dim
        inner = heads * head_dim
        self.qkv = nn.Linear(teacher_dim, 3 * inner)
        self.out = nn.Linear(inner, student_dim)

    def forward(self, f_teacher: Tensor) -> Tensor:
        """``f_teacher`` (B, M, Ct) -> (B, M, Cs)."""
        b, m, _ = f_teacher.shape
        qkv = self.qkv(f_teacher).reshape(b, m, 3, self.heads, self.head_dim)
        q, k, v = qkv.permute(2, 0, 3, 1, 4)  # each (B, H, M, d)
        h = F.scaled_dot_product_attention(q, k, v)  # (B, H, M, d)
        return self.out(h.transpose(1, 2).reshape(b, m, -1))


class Distiller(nn.Module):
    """The trainable parts of distillation (geo projection, attention projector) and its losses."""

    def __init__(
        self, teacher_dim: int, student_dim: int, cfg: DistillConfig | None = None
    ) -> None:
        super().__init__()
        self.cfg = cfg or DistillConfig()
        self.geo_proj: nn.Module = (
            nn.Identity()
            if teacher_dim == student_dim
            else nn.Linear(student_dim, teacher_dim, bias=False)
        )
        self.att = AttentionTransfer(
            teacher_dim, student_dim, heads=self.cfg.heads, head_dim=self.cfg.head_dim
        )

    def forward(
        self, f_student: Tensor, targets: TeacherTargets, anchor_idx: Tensor
    ) -> dict[str, Tensor]:
        """Return {"geo": L_geo, "att": L_att, "kd": w_att L_att + w_geo L_geo}.

        ``f_student`` (B, N, Cs); ``targets`` from :func:`teacher_targets` (live or cached);
        ``anchor_idx`` (B, A, K) from :func:`anchor_neighbours` of the same clouds.
        """
        cfg = self.cfg
        # relations are linear in the features: relate first, then project the A anchors
        # rather than all N points
        geo = F.mse_loss(self.geo_proj(relations(f_student, anchor_idx)), targets.relations)
        m = targets.features.shape[1]
        att = F.mse_loss(f_student[:, :m], self.att(targets.features.to(f_student.dtype)))
        return {"geo": geo, "att": att, "kd": cfg.w_att * att + cfg.w_geo * geo}


class Objective(torch.nn.Module):
    """The trained modules (network, distiller) and the loss of one shard of a batch.

    One module, so DistributedDataParallel wraps and averages all trained weights at once.
    The weighted NLL is normalised by the weight sum of the *global* batch (all-reduced) and
    the distillation means by the shard's share of it, then multiplied by the number of
    processes, which DDP divides by: N processes give the gradients of one process on the
    whole batch.
    """

    def __init__(self, net: torch.nn.Module, distiller: Distiller | None, weight: torch.Tensor):
        super().__init__()
        self.net, self.distiller = net, distiller
        self.register_buffer("weight", weight)

    def forward(
        self,
        xyz: torch.Tensor,
        target: torch.Tensor,
        *,
        text: torch.Tensor | None,
        structure: dict[str, torch.Tensor] | None,
        targets: TeacherTargets | None,
        anchor_idx: torch.Tensor | None,
        ctx: DistContext,
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """Return (the loss to back-propagate, this shard's parts of the batch's losses).

        Every rank holds an equal shard (``DistributedSampler``), 1 / world of the batch.
        """
        share = 1.0 / ctx.world
        if text is None:
            log_probs, feats = self.net(xyz, fps_sorted=True, structure=structure)
        else:
            log_probs, feats = self.net(xyz, text, fps_sorted=True, structure=structure)
        flat_t = target.reshape(-1)
        valid = flat_t != IGNORE_INDEX
        w = self.weight[flat_t.clamp_min(0)] * valid
        nll = -log_probs.reshape(-1, log_probs.shape[-1]).gather(1, flat_t.clamp_min(0)[:, None])
        total_w = all_reduce_sum(w.sum().detach(), ctx).clamp_min(1e-12)
        point = (nll[:, 0] * w).sum() / total_w  # this shard's part of the batch's NLL
        total = point
        parts = {"point": float(point.detach())}
        if self.distiller is not None and targets is not None and anchor_idx is not None:
            kd = self.distiller(feats, targets, anchor_idx)
            total = total + kd["kd"] * share
            parts.update(
                att=float(kd["att"].detach()) * share, geo=float(kd["geo"].detach()) * share
            )
        parts["loss"] = float(total.detach())
        # ``parts`` summed over the ranks are the batch's values; DDP averages the gradients
        return total * ctx.world, parts
