"""Heads: per-point features (B, N, D) and label embeddings (L, D) -> log-probabilities (B, N, L).

- ``cosine``: OpenAD's head, ``logit_scale * cos(P_j, T_i)`` with a learnable ``logit_scale``
  initialised to ln(1/0.07) and used raw (not exponentiated, as in OpenAD's code), then
  log-softmax over the labels.
- ``tpc``: OpenKD's text-point correlation. ``w_ij = sigmoid(T_i . P_j)`` weighs how much point
  j speaks for label i; the text-aware label feature is the weighted mean of the point
  features ``T^_i = sum_j w_ij P_j / sum_j w_ij``; the score is ``A_ji = cos(P_j, T^_i)``,
  softmax over the labels with the same learnable temperature. The paper writes
  ``sum_j sigma(w_ij P_j)``; applying the sigmoid per point and channel needs a (B, L, N, D)
  tensor (hundreds of MB per training batch), so the default applies the sigmoid once, in
  ``w_ij``, the reading that keeps ``T^_i`` a weighted mean of point features;
  ``tpc_literal`` is the paper's form, built one label at a time.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

HEADS: tuple[str, ...] = ("cosine", "tpc", "tpc_literal")
LOGIT_SCALE_INIT = math.log(1.0 / 0.07)


def cosine(feats: Tensor, text: Tensor) -> Tensor:
    """Return cos(P_j, T_i) (B, N, L) for ``feats`` (B, N, D) and ``text`` (L, D).

    The dot products are scaled by each point's inverse norm instead of normalising the
    (B, N, D) features first: the same values (eps as ``F.normalize``), but forward and
    backward touch the large tensor twice instead of about eight times.
    """
    inv_norm = torch.rsqrt((feats * feats).sum(-1, keepdim=True).clamp_min(1e-24))  # (B, N, 1)
    return (feats @ F.normalize(text, dim=-1).T) * inv_norm


class CosineHead(nn.Module):
    """OpenAD's cosine head (one weight: ``logit_scale``)."""

    def __init__(self) -> None:
        super().__init__()
        self.logit_scale = nn.Parameter(torch.tensor(LOGIT_SCALE_INIT))

    def forward(self, feats: Tensor, text: Tensor) -> Tensor:
        """``feats`` (B, N, D), ``text`` (L, D) -> log-probabilities (B, N, L)."""
        return torch.log_softmax(self.logit_scale * cosine(feats, text), dim=-1)


class TPCHead(nn.Module):
    """OpenKD's text-point correlation head (one weight: the temperature ``logit_scale``)."""

    def __init__(self) -> None:
        super().__init__()
        self.logit_scale = nn.Parameter(torch.tensor(LOGIT_SCALE_INIT))

    def forward(self, feats: Tensor, text: Tensor) -> Tensor:
        """``feats`` (B, N, D), ``text`` (L, D) -> log-probabilities (B, N, L)."""
        t = F.normalize(text, dim=-1)
        w = torch.sigmoid(torch.einsum("bnd,ld->bln", feats, t))  # (B, L, N)
        t_hat = self.pooled(w, feats) / w.sum(-1, keepdim=True).clamp_min(1e-6)  # (B, L, D)
        cos = F.normalize(feats, dim=-1) @ F.normalize(t_hat, dim=-1).transpose(1, 2)  # (B, N, L)
        return torch.log_softmax(self.logit_scale * cos, dim=-1)

    @staticmethod
    def pooled(w: Tensor, feats: Tensor) -> Tensor:
        """``sum_j w_ij P_j`` (B, L, D) for ``w`` (B, L, N) and ``feats`` (B, N, D)."""
        return torch.bmm(w, feats)


class TPCLiteralHead(TPCHead):
    """OpenKD's text-point correlation as the paper writes it: ``T^_i = sum_j sigma(w_ij P_j)
    / sum_j w_ij``, the sigmoid applied to every channel of ``w_ij P_j``.

    The (B, L, N, D) tensor of that form is built one label at a time (a (B, N, D) slice each),
    so memory stays at the size of the point features times the label count kept for the
    backward pass; it is several times slower than :class:`TPCHead` on a CPU. An option for the
    ablation, to compare against the weighted-mean reading.
    """

    @staticmethod
    def pooled(w: Tensor, feats: Tensor) -> Tensor:
        """``sum_j sigma(w_ij P_j)`` (B, L, D), one label's (B, N, D) slice at a time."""
        return torch.stack(
            [torch.sigmoid(w[:, i, :, None] * feats).sum(1) for i in range(w.shape[1])], dim=1
        )


def build_head(name: str) -> nn.Module:
    """Return head ``name`` (one of :data:`HEADS`)."""
    if name == "cosine":
        return CosineHead()
    if name == "tpc":
        return TPCHead()
    if name == "tpc_literal":
        return TPCLiteralHead()
    raise ValueError(f"unknown head {name!r}: use one of {', '.join(HEADS)}")
