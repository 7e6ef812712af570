"""PointNet++ in pure torch, vectorised over the batch: sampling, grouping, SA and FP layers.

No compiled extensions: farthest point sampling, ball query and k-nearest neighbours are
batched tensor ops. The layers follow the reference implementation (Qi et al., and the
``pointnet2_ops`` port used by OpenAD): 1x1 ``Conv2d``/``Conv1d`` + ``BatchNorm`` + ReLU
shared MLPs, so parameter counts match the published networks exactly.

Sampling convention ("FPS order"): a cloud whose first ``m`` points are its farthest point
sample of size ``m``, for every ``m``, needs no sampling at run time: the sample is a prefix.
A greedy FPS ordering has this property, so the data pipeline orders each cloud once
(``afford_logs.model.sampling.fps_order``, C++) and the networks take ``xyz[:, :m]``; with
``fps_sorted=False`` they run the torch FPS below instead.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def square_distance(src: Tensor, dst: Tensor) -> Tensor:
    """Return squared distances (B, S, N) between ``src`` (B, S, 3) and ``dst`` (B, N, 3)."""
    dist = -2.0 * torch.bmm(src, dst.transpose(1, 2))  # (B, S, N)
    dist += (src * src).sum(-1, keepdim=True)
    dist += (dst * dst).sum(-1).unsqueeze(1)
    return dist.clamp_min_(0.0)


def flat_rows(idx: Tensor, n: int) -> Tensor:
    """Rows ``idx`` (B, ...) into each cloud's N rows -> rows of the flattened (B * N) batch."""
    b = idx.shape[0]
    return idx + (torch.arange(b, device=idx.device) * n).view(b, *([1] * (idx.dim() - 1)))


def index_points(points: Tensor, idx: Tensor) -> Tensor:
    """Gather rows: ``points`` (B, N, C), ``idx`` (B, *S) int64 -> (B, *S, C).

    One ``index_select`` over the flattened (B * N, C) rows: about twice as fast on a CPU as
    ``torch.gather`` with an index expanded over the channels.
    """
    b, n, c = points.shape
    flat = flat_rows(idx, n).reshape(-1)
    return points.reshape(b * n, c).index_select(0, flat).reshape(*idx.shape, c)


def farthest_point_sample(xyz: Tensor, npoint: int) -> Tensor:
    """Return (B, npoint) indices of a greedy farthest point sample starting at point 0.

    One step per sampled point, each vectorised over the batch and the N points (the loop is
    over the sample, not the points). The result is an FPS order: its prefixes are FPS samples.
    """
    b, n, _ = xyz.shape
    npoint = min(npoint, n)
    idx = torch.zeros(b, npoint, dtype=torch.long, device=xyz.device)
    dist = torch.full((b, n), float("inf"), device=xyz.device, dtype=xyz.dtype)
    far = torch.zeros(b, dtype=torch.long, device=xyz.device)
    rows = torch.arange(b, device=xyz.device)
    for i in range(npoint):
        idx[:, i] = far
        centre = xyz[rows, far].unsqueeze(1)  # (B, 1, 3)
        dist = torch.minimum(dist, ((xyz - centre) ** 2).sum(-1))
        far = dist.argmax(-1)
    return idx


def sample_prefix(xyz: Tensor, npoint: int, *, fps_sorted: bool) -> Tensor:
    """Return the (B, npoint, 3) FPS sample: the prefix for FPS-ordered input, else torch FPS."""
    if fps_sorted:
        return xyz[:, :npoint]
    return index_points(xyz, farthest_point_sample(xyz, npoint))


def ball_query(sqrdists: Tensor, radius: float, nsample: int) -> Tensor:
    """Return (B, S, nsample) indices of the first ``nsample`` points within ``radius``.

    ``sqrdists`` (B, S, N) from :func:`square_distance`. As in the reference CUDA kernel the
    lowest indices win and empty slots repeat the first neighbour found (the centre itself is
    always within its ball when centres are drawn from the points).
    """
    n = sqrdists.shape[-1]
    nsample = min(nsample, n)
    ar = torch.arange(n, device=sqrdists.device).expand_as(sqrdists)
    idx = torch.where(sqrdists > radius * radius, n, ar)  # (B, S, N)
    idx = torch.topk(idx, nsample, dim=-1, largest=False, sorted=True).values  # (B, S, k)
    first = idx[..., :1].expand_as(idx)
    return torch.where(idx == n, first, idx)


def knn(sqrdists: Tensor, k: int, dim: int = -1) -> Tensor:
    """Return indices of the ``k`` smallest entries of ``sqrdists`` along ``dim``."""
    k = min(k, sqrdists.shape[dim])
    return torch.topk(sqrdists, k, dim=dim, largest=False, sorted=False).indices


def interpolation_weights(xyz1: Tensor, xyz2: Tensor, *, k: int = 3) -> tuple[Tensor, Tensor]:
    """Return the ``k`` nearest of ``xyz2`` (B, S, 3) for each of ``xyz1`` (B, N, 3), and weights.

    ``(idx (B, N, k), w (B, N, k))``: PointNet++'s inverse squared distance weights, summing to
    1 per target. Both are unchanged by rotation, translation and uniform scale of the cloud.
    """
    d, idx = torch.topk(
        square_distance(xyz1, xyz2), min(k, xyz2.shape[1]), dim=-1, largest=False
    )  # (B, N, k)
    w = 1.0 / (d + 1e-8)
    return idx, w / w.sum(-1, keepdim=True)


def interpolate(feats: Tensor, idx: Tensor, w: Tensor) -> Tensor:
    """Weighted sum of gathered rows: ``feats`` (B, S, C), ``idx``/``w`` (B, N, k) -> (B, N, C).

    One ``embedding_bag`` (gather, weigh and sum in one kernel, backward an index-add): about
    4x faster on a CPU than gathering (B, N, k, C) and summing.
    """
    b, s, c = feats.shape
    out = F.embedding_bag(
        flat_rows(idx, s).reshape(-1, idx.shape[-1]),
        feats.reshape(b * s, c),
        per_sample_weights=w.reshape(-1, w.shape[-1]).to(feats.dtype),
        mode="sum",
    )
    return out.reshape(b, idx.shape[1], c)


def _mlp(in_ch: int, widths: tuple[int, ...] | list[int], *, dims: int) -> nn.Sequential:
    """Shared MLP: per width a 1x1 convolution, batch norm and ReLU, over ``dims`` (1 or 2)."""
    conv, norm = (nn.Conv1d, nn.BatchNorm1d) if dims == 1 else (nn.Conv2d, nn.BatchNorm2d)
    layers: list[nn.Module] = []
    for w in widths:
        layers += [conv(in_ch, w, 1), norm(w), nn.ReLU(inplace=True)]
        in_ch = w
    return nn.Sequential(*layers)


def group(xyz: Tensor, new_xyz: Tensor, feats: Tensor | None, idx: Tensor) -> Tensor:
    """Group neighbours: relative xyz ++ features -> (B, C+3, S, K) channels first."""
    grouped_xyz = index_points(xyz, idx) - new_xyz.unsqueeze(2)  # (B, S, K, 3)
    if feats is not None:
        grouped = torch.cat([index_points(feats, idx), grouped_xyz], dim=-1)  # (B, S, K, C+3)
    else:
        grouped = grouped_xyz
    return grouped.permute(0, 3, 1, 2)  # (B, C+3, S, K)


class SetAbstraction(nn.Module):
    """Single-scale set abstraction (SSG) with ball query, or group-all.

    ``forward(xyz (B, N, 3), feats (B, N, C) | None, new_xyz (B, S, 3) | None)`` ->
    ``(new_xyz, new_feats (B, S, C'))``.
    """

    def __init__(
        self,
        in_channel: int,
        mlp: tuple[int, ...] | list[int],
        *,
        radius: float | None = None,
        nsample: int | None = None,
        group_all: bool = False,
    ) -> None:
        super().__init__()
        self.radius, self.nsample, self.group_all = radius, nsample, group_all
        self.mlp = _mlp(in_channel + 3, mlp, dims=2)
        self.out_channel = mlp[-1]

    def neighbours(self, xyz: Tensor, new_xyz: Tensor) -> Tensor:
        """Return the (B, S, nsample) ball-query indices of ``new_xyz`` into ``xyz``."""
        assert self.radius is not None and self.nsample is not None
        return ball_query(square_distance(new_xyz, xyz), self.radius, self.nsample)

    def forward(
        self,
        xyz: Tensor,
        feats: Tensor | None,
        new_xyz: Tensor | None = None,
        *,
        idx: Tensor | None = None,
    ) -> tuple[Tensor, Tensor]:
        """``idx`` (B, S, nsample): precomputed :meth:`neighbours` (cached structure)."""
        if self.group_all:
            # Reference PN2 group-all: absolute xyz ++ features, one group.
            grouped = xyz if feats is None else torch.cat([xyz, feats], dim=-1)  # (B, N, C+3)
            h = self.mlp(grouped.transpose(1, 2).unsqueeze(-1))  # (B, C', N, 1)
            out = h.amax(dim=2).transpose(1, 2)  # (B, 1, C')
            return xyz.new_zeros(xyz.shape[0], 1, 3), out
        assert new_xyz is not None
        if idx is None:
            idx = self.neighbours(xyz, new_xyz)
        h = self.mlp(group(xyz, new_xyz, feats, idx))  # (B, C', S, K)
        return new_xyz, h.amax(dim=-1).transpose(1, 2)  # (B, S, C')


class SetAbstractionMsg(nn.Module):
    """Multi-scale set abstraction (MSG): one ball query + MLP per radius, outputs concatenated."""

    def __init__(
        self,
        in_channel: int,
        radii: tuple[float, ...] | list[float],
        nsamples: tuple[int, ...] | list[int],
        mlps: tuple[tuple[int, ...], ...] | list[list[int]],
    ) -> None:
        super().__init__()
        self.radii, self.nsamples = tuple(radii), tuple(nsamples)
        self.mlps = nn.ModuleList(_mlp(in_channel + 3, m, dims=2) for m in mlps)
        self.out_channel = sum(m[-1] for m in mlps)

    def neighbours(self, xyz: Tensor, new_xyz: Tensor) -> list[Tensor]:
        """Return one (B, S, nsample) ball-query index tensor per radius."""
        sqrdists = square_distance(new_xyz, xyz)  # (B, S, N), shared by the scales
        return [ball_query(sqrdists, r, k) for r, k in zip(self.radii, self.nsamples, strict=True)]

    def forward(
        self,
        xyz: Tensor,
        feats: Tensor | None,
        new_xyz: Tensor,
        *,
        idx: list[Tensor] | None = None,
    ) -> tuple[Tensor, Tensor]:
        """``idx``: precomputed :meth:`neighbours` (cached structure)."""
        if idx is None:
            idx = self.neighbours(xyz, new_xyz)
        outs = []
        for scale_idx, mlp in zip(idx, self.mlps, strict=True):
            outs.append(mlp(group(xyz, new_xyz, feats, scale_idx)).amax(dim=-1))  # (B, C', S)
        return new_xyz, torch.cat(outs, dim=1).transpose(1, 2)  # (B, S, sum C')


class FeaturePropagation(nn.Module):
    """Feature propagation: 3-NN inverse-distance interpolation, skip concat, shared MLP.

    ``forward(xyz1 (B, N, 3), xyz2 (B, S, 3), feats1 (B, N, C1) | None, feats2 (B, S, C2))``
    -> (B, N, C').
    """

    def __init__(self, in_channel: int, mlp: tuple[int, ...] | list[int]) -> None:
        super().__init__()
        self.mlp = _mlp(in_channel, mlp, dims=1)
        self.out_channel = mlp[-1]

    def forward(
        self,
        xyz1: Tensor,
        xyz2: Tensor,
        feats1: Tensor | None,
        feats2: Tensor,
        *,
        interp: tuple[Tensor, Tensor] | None = None,
    ) -> Tensor:
        """``interp``: precomputed :func:`interpolation_weights` of ``xyz1`` from ``xyz2``."""
        if feats2.shape[1] == 1:
            up = feats2.expand(-1, xyz1.shape[1], -1)
        else:
            idx, w = interp if interp is not None else interpolation_weights(xyz1, xyz2)
            up = interpolate(feats2, idx, w)  # (B, N, C2)
        h = up if feats1 is None else torch.cat([feats1, up], dim=-1)
        return self.mlp(h.transpose(1, 2)).transpose(1, 2)  # (B, N, C')


__all__ = [
    "FeaturePropagation",
    "SetAbstraction",
    "SetAbstractionMsg",
    "ball_query",
    "farthest_point_sample",
    "flat_rows",
    "group",
    "index_points",
    "interpolate",
    "interpolation_weights",
    "knn",
    "sample_prefix",
    "square_distance",
]
