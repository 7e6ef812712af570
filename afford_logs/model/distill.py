"""Knowledge distillation (OpenKD): geometry and attention transfer, and the point loss.

Teacher and student see the same FPS-ordered cloud ``xyz`` (B, N, 3); the teacher's
per-point features ``f_t`` (B, N, Ct) are computed without gradients (the teacher is frozen),
the student's ``f_s`` (B, N, Cs) with.

- ``geo_transfer``: anchors are the FPS sample of ratio r = 0.25 (the first N/4 rows of an
  FPS-ordered cloud); for each anchor a, the relation ``R^a = mean_k [(p_k - p_a) ++ (F_k - F_a)]``
  over its K = 12 nearest other points; MSE between the teacher's and the student's relations.
  The teacher (128-d) and student (384-d with MiniLM) widths differ, so the student features go
  through a linear projection to the teacher width first (trained with the student; with equal
  widths it is the identity). The coordinate half of the relation is the same for both
  networks, so it adds nothing to the loss; it is kept so the definition reads as the paper's.
- ``att_transfer``: multi-head self-attention (12 heads x 64) over the teacher features, output
  projected to the student width, MSE against the student features; the attention projector
  is trained with the student. Attention runs over the FPS anchors (512 of 2048 points by
  default, ``att_points``): full attention over 2048 points costs ~16x more on a CPU for the
  same transfer of context.

Total: ``L = L_point + w_att L_att + w_geo L_geo`` with OpenKD's 0.9 and 0.7 by default.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from afford_logs.model.pointnet2 import index_points, square_distance

IGNORE_INDEX = -100
"""Target of points the loss ignores (the held-out labels)."""


@dataclass
class DistillConfig:
    """Weights and sizes of the distillation losses."""

    w_att: float = 0.9
    w_geo: float = 0.7
    anchor_ratio: float = 0.25
    k: int = 12
    heads: int = 12
    head_dim: int = 64
    att_points: int | None = 512


def point_loss(log_probs: Tensor, target: Tensor, weight: Tensor | None = None) -> Tensor:
    """Weighted NLL over points: ``log_probs`` (B, N, L), ``target`` (B, N) with IGNORE_INDEX."""
    return F.nll_loss(
        log_probs.reshape(-1, log_probs.shape[-1]),
        target.reshape(-1),
        weight=weight,
        ignore_index=IGNORE_INDEX,
    )


def _relations(xyz: Tensor, feats: Tensor, n_anchor: int, idx: Tensor) -> Tensor:
    """Return (B, A, 3 + C): mean over neighbours of (p_k - p_a) ++ (F_k - F_a)."""
    rel_xyz = index_points(xyz, idx) - xyz[:, :n_anchor].unsqueeze(2)  # (B, A, K, 3)
    rel_f = index_points(feats, idx) - feats[:, :n_anchor].unsqueeze(2)  # (B, A, K, C)
    return torch.cat([rel_xyz, rel_f], dim=-1).mean(dim=2)


def anchor_neighbours(xyz: Tensor, *, ratio: float = 0.25, k: int = 12) -> tuple[int, Tensor]:
    """Return (A, (B, A, K) indices of each FPS anchor's K nearest other points)."""
    n = xyz.shape[1]
    n_anchor = max(1, round(ratio * n))
    d = square_distance(xyz[:, :n_anchor], xyz)  # (B, A, N)
    kk = min(k + 1, n)
    idx = torch.topk(d, kk, dim=-1, largest=False, sorted=True).indices  # (B, A, K+1)
    return n_anchor, idx[..., 1:] if kk > 1 else idx  # drop the anchor itself


def geo_transfer(
    xyz: Tensor, f_teacher: Tensor, f_student: Tensor, *, ratio: float = 0.25, k: int = 12
) -> Tensor:
    """MSE between teacher and student neighbourhood relations at FPS anchors.

    ``xyz`` (B, N, 3) in FPS order; features (B, N, C) of equal width (project first).
    """
    n_anchor, idx = anchor_neighbours(xyz, ratio=ratio, k=k)
    r_t = _relations(xyz, f_teacher, n_anchor, idx)
    r_s = _relations(xyz, f_student, n_anchor, idx)
    return F.mse_loss(r_s, r_t)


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

    def forward(self, xyz: Tensor, f_teacher: Tensor, f_student: Tensor) -> dict[str, Tensor]:
        """Return {"geo": L_geo, "att": L_att, "kd": w_att L_att + w_geo L_geo}."""
        cfg = self.cfg
        f_teacher = f_teacher.detach()
        geo = geo_transfer(
            xyz, f_teacher, self.geo_proj(f_student), ratio=cfg.anchor_ratio, k=cfg.k
        )
        m = xyz.shape[1] if cfg.att_points is None else min(cfg.att_points, xyz.shape[1])
        att = F.mse_loss(f_student[:, :m], self.att(f_teacher[:, :m]))
        return {"geo": geo, "att": att, "kd": cfg.w_att * att + cfg.w_geo * geo}
