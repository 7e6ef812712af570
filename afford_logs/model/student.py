"""Our CPU student: kNN set abstraction over FPS-ordered clouds and a light decoder.

Inputs arrive in FPS order (the data pipeline orders each cloud once with a C++ FPS), so every
level's centres are a prefix of the previous level and need no sampling; one distance matrix
per level serves the kNN grouping, and one per decoder step the 3-NN interpolation back
(:meth:`StudentNet.structure`, cacheable per cloud: :mod:`afford_logs.model.structure`).

Local aggregation, two variants (``StudentConfig.aggregation``):

- ``edge``: EdgeConv-like ``max_k relu(BN(W [p_j - p_i, f_j, f_i]))``, the first linear layer
  split so that it runs per point before the gather (the shipped checkpoint until 2026-12);
- ``max``: ``relu(BN(max_k (W_n f_j + W_p (p_j - p_i)) + W_c f_i))``, whose only per-edge
  work is one gather-and-max kernel: about 2x cheaper per training step at the same widths.

Both end in PointNeXt-style MLPs per centre after the pooling, a 3-NN feature-propagation
decoder with a global feature, and a linear + BN output to the text width.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from afford_logs.model.pointnet2 import flat_rows, index_points, interpolate, knn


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

    def forward(self, x: Tensor, *, first: int = 0) -> Tensor:
        """``x`` (..., C) through the layers from ``first`` on (the ones before it already ran)."""
        shape = x.shape[:-1]
        h = x.reshape(-1, x.shape[-1])
        for lin, bn in zip(self.linears[first:], self.norms[first:], strict=True):
            if self.training:
                h = torch.relu(bn(lin(h)))
            else:  # BN folded into the linear layer: one matmul + bias per layer
                assert isinstance(bn, nn.modules.batchnorm._BatchNorm) and isinstance(
                    lin, nn.Linear
                )
                scale, shift = _bn_affine(bn)
                h = torch.addmm(shift, h, (lin.weight * scale[:, None]).T).relu_()
        return h.reshape(*shape, h.shape[-1])


def _folded_decoder_step(
    mlp: nn.Module, up: Tensor, idx: Tensor, w: Tensor, skip: Tensor, glob: Tensor | None
) -> Tensor:
    """An eval-mode decoder step ``mlp([interpolate(up), skip, glob])`` without building the
    concatenation: ``W [interp(u), s, g] = interp(W_u u) + W_s s + W_g g`` (the interpolation
    weights sum to 1 per point and the map is linear), so the first layer runs on the coarse
    level's rows instead of the fine level's (4x fewer), the global feature's part once per
    cloud, and the interpolation gathers the layer's width instead of the coarse level's.
    ``up`` (B, S, Cu), ``idx`` / ``w`` (B, N, 3), ``skip`` (B, N, Cs), ``glob`` (B, 1, Cg).
    """
    assert isinstance(mlp, _RowMLP)
    lin, bn = mlp.linears[0], mlp.norms[0]
    assert isinstance(lin, nn.Linear) and isinstance(bn, nn.modules.batchnorm._BatchNorm)
    scale, shift = _bn_affine(bn)
    weight = lin.weight * scale[:, None]  # (H, Cu + Cs + Cg), BN folded in
    cu, cs = up.shape[-1], skip.shape[-1]
    b, n = skip.shape[:2]
    coarse = torch.mm(up.reshape(-1, cu), weight[:, :cu].T).reshape(b, up.shape[1], -1)
    h = torch.addmm(shift, skip.reshape(-1, cs), weight[:, cu : cu + cs].T).reshape(b, n, -1)
    h += interpolate(coarse, idx, w)
    if glob is not None:
        h += glob @ weight[:, cu + cs :].T  # (B, 1, H): once per cloud
    return mlp(h.relu_(), first=1)  # the layers after the first, folded as in eval mode


def _bn_affine(bn: nn.modules.batchnorm._BatchNorm) -> tuple[Tensor, Tensor]:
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


def gather_max(feats: Tensor, idx: Tensor) -> Tensor:
    """Max-pool ``feats`` (B, N, C) over the neighbour lists ``idx`` (B, S, K) -> (B, S, C).

    With gradients, ``embedding_bag(mode="max")`` gathers and reduces in one kernel and its
    backward scatters to the arg-max rows only, instead of building a (B, S, K, C) gradient
    as ``amax`` does. Without (inference), one gather of (B * S, C) rows per neighbour
    rank, each folded into a running maximum: the same values as ``amax`` over the gathered
    (B, S, K, C), whose tensor (12 MB for the shipped model's first level) leaves the cache,
    in half its time (1.2 vs 2.2-2.7 ms per level for 3 clouds on one thread).
    """
    b, n, c = feats.shape
    if not feats.requires_grad:
        rows = feats.reshape(b * n, c)
        ranks = flat_rows(idx, n).reshape(-1, idx.shape[-1]).T.contiguous()  # (K, B * S)
        out = rows.index_select(0, ranks[0])
        for k in range(1, ranks.shape[0]):
            torch.maximum(out, rows.index_select(0, ranks[k]), out=out)
        return out.reshape(b, idx.shape[1], c)
    out = F.embedding_bag(
        flat_rows(idx, n).reshape(-1, idx.shape[-1]), feats.reshape(b * n, c), mode="max"
    )
    return out.reshape(b, idx.shape[1], c)


class MaxAggregation(EdgeAggregation):
    """``MLP(relu(BN(max_k (W_n f_j + W_p (p_j - p_i)) + W_c f_i)))`` over the kNN of a centre.

    ``W_p (p_j - p_i) = (W_p p)_j - (W_p p)_i`` and the centre term does not depend on k, so
    the maximum is taken over one per-point linear map ``W_n f + W_p p``, gathered; the only
    per-edge work is that gather and its max (:func:`gather_max`), 10x cheaper than an
    activation and a BatchNorm over every edge (:class:`EdgeAggregation`). A max over linear
    functions of the neighbours' positions is the support function of the neighbourhood in
    ``H`` learned directions: local extent and shape, with the features riding along. The
    weights are :class:`EdgeAggregation`'s; only the order of the max and the BatchNorm
    differs.
    """

    def forward(self, xyz: Tensor, feats: Tensor, n_centres: int, idx: Tensor) -> Tensor:
        """``xyz`` (B, N, 3), ``feats`` (B, N, C), ``idx`` (B, S, K) into N -> (B, S, C')."""
        pos = self.w_pos(xyz)  # (B, N, H)
        pooled = gather_max(self.w_nbr(feats) + pos, idx)  # (B, S, H)
        h = pooled - pos[:, :n_centres] + self.w_ctr(feats[:, :n_centres])
        b, s, c = h.shape
        h = torch.relu(self.bn0(h.reshape(-1, c))).reshape(b, s, c)
        if self.rest is not None:
            h = self.rest(h)  # (B, S, C') per centre
        return h


AGGREGATIONS: dict[str, type[EdgeAggregation]] = {"edge": EdgeAggregation, "max": MaxAggregation}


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
    aggregation: str = "edge"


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
            agg = AGGREGATIONS[cfg.aggregation](widths[-1], tuple(mlp))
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

    def structure(self, xyz: Tensor) -> dict[str, Tensor]:
        """Neighbourhoods of FPS-ordered clouds (B, N, 3): what the forward pass would compute.

        ``knn{l}`` (B, S_l, K_l) per level; ``up{i}.idx`` / ``up{i}.w`` (B, N_{l-1}, 3) the
        3-NN interpolation of each decoder step. kNN sets and inverse-distance weights do not
        change under rotation, translation and uniform scale, so the structure of a cloud
        serves every such augmentation of it.
        """
        out: dict[str, Tensor] = {}
        sizes = [xyz.shape[1]]
        for i, (npoint, k, _) in enumerate(self.cfg.levels):
            src = xyz[:, : sizes[-1]]
            s = min(npoint, sizes[-1])
            out[f"knn{i}"] = knn(torch.cdist(src[:, :s], src), k)  # (B, S, K)
            sizes.append(s)
        for i in range(len(self.cfg.levels)):
            lvl = len(self.cfg.levels) - i
            # targets x centres, contiguous: top-k along the last dim is ~2x faster than on
            # the transposed grouping matrix
            d = torch.cdist(xyz[:, : sizes[lvl - 1]], xyz[:, : sizes[lvl]])  # (B, N_{l-1}, S_l)
            dd, idx = torch.topk(d, min(3, d.shape[-1]), dim=-1, largest=False)  # (B, N, 3)
            w = 1.0 / (dd * dd + 1e-8)  # inverse squared distance, as PointNet++
            out[f"up{i}.idx"], out[f"up{i}.w"] = idx, w / w.sum(-1, keepdim=True)
        return out

    def neighbourhood_levels(self) -> tuple[tuple[int, int], ...]:
        """(centres, neighbours) per level: what :func:`afford_logs.geometry.neighbours.
        cloud_structure` needs to compute this network's structure away from it."""
        return tuple((npoint, k) for npoint, k, _ in self.cfg.levels)

    def structure_kdtree(self, xyz: Tensor) -> dict[str, Tensor]:
        """:meth:`structure` from C++ KD-trees (pykdtree's), for inference on the CPU.

        One tree per level and cloud instead of (B, S, N) distance matrices and their top-k:
        2.5x less CPU for the shipped student's three 2048-point clouds (26 -> 10 ms on one
        thread, with scipy's cKDTree; pykdtree gives the same rows and distances in 0.6x
        cKDTree's time). The distances are exact (float64), where :meth:`structure`'s float32
        ``cdist`` rounds (and rounds differently on other CPUs): the neighbour sets are the
        same except where two candidates lie within that rounding of each other.
        """
        from afford_logs.geometry.neighbours import cloud_structure, stack_structures

        pts = xyz.detach().cpu().numpy().astype(np.float64)
        levels = self.neighbourhood_levels()
        arrays = stack_structures([cloud_structure(cloud, levels) for cloud in pts])
        out = {name: torch.from_numpy(a) for name, a in arrays.items()}
        return {name: t.to(xyz.device) for name, t in out.items()}

    def forward(
        self, xyz: Tensor, *, fps_sorted: bool = False, structure: dict[str, Tensor] | None = None
    ) -> Tensor:
        """``structure``: :meth:`structure` of the same (FPS-ordered) clouds, or None.

        In eval mode on the CPU without gradients the structure comes from
        :meth:`structure_kdtree`.
        """
        st = check_structure(structure, fps_sorted)
        if not fps_sorted:
            from afford_logs.model.pointnet2 import farthest_point_sample

            n_first = min(self.cfg.levels[0][0], xyz.shape[1])
            first = farthest_point_sample(xyz, n_first)  # (B, S)
            rest_mask = torch.ones(xyz.shape[:2], dtype=torch.bool, device=xyz.device)
            rest_mask.scatter_(1, first, False)
            rest = rest_mask.nonzero()[:, 1].reshape(xyz.shape[0], -1)
            order = torch.cat([first, rest], dim=1)
            inverse = torch.argsort(order, dim=1)
            feats = self._forward_sorted(index_points(xyz, order), None)
            return index_points(feats, inverse)
        return self._forward_sorted(xyz, st)

    def _forward_sorted(self, xyz: Tensor, st: dict[str, Tensor] | None) -> Tensor:
        b, n, _ = xyz.shape
        flat = self.point_features(xyz, st).reshape(b * n, -1)
        if self.training:
            out = self.out_bn(self.out(flat))
        else:
            weight, bias = self.folded_out()
            out = torch.addmm(bias, flat, weight.T)
        return out.reshape(b, n, -1)  # (B, N, D)

    def point_features(self, xyz: Tensor, st: dict[str, Tensor] | None = None) -> Tensor:
        """(B, N, C) the decoder's features of FPS-ordered clouds ``xyz`` (B, N, 3), before
        the output layer to the text width."""
        if st is None:
            inference = not (self.training or torch.is_grad_enabled()) and xyz.device.type == "cpu"
            st = self.structure_kdtree(xyz) if inference else self.structure(xyz)
        level_xyz = [xyz]
        level_feats = [self.stem(xyz)]  # (B, N, C0)
        for i, agg in enumerate(self.levels):
            src_xyz = level_xyz[-1]
            idx = st[f"knn{i}"]  # (B, S, K)
            s = idx.shape[1]
            level_feats.append(agg(src_xyz, level_feats[-1], s, idx))
            level_xyz.append(src_xyz[:, :s])
        up = level_feats[-1]
        if self.cfg.use_global:
            glob = up.amax(dim=1, keepdim=True)  # (B, 1, C)
        for i, mlp in enumerate(self.fps):
            lvl = len(self.cfg.levels) - i  # up lives on level_xyz[lvl]
            idx, w = st[f"up{i}.idx"], st[f"up{i}.w"]
            g = glob if self.cfg.use_global and i == 0 else None
            if not self.training:
                up = _folded_decoder_step(mlp, up, idx, w, level_feats[lvl - 1], g)
                continue
            interp = interpolate(up, idx, w)  # (B, N_{l-1}, C)
            parts = [interp, level_feats[lvl - 1]]
            if g is not None:
                parts.append(g.expand(-1, interp.shape[1], -1))
            up = mlp(torch.cat(parts, dim=-1))
        return up

    def folded_out(self) -> tuple[Tensor, Tensor]:
        """The eval-mode output layer (linear + BatchNorm) as one affine map: ``(W (D, C),
        b (D,))`` with ``out = f @ W.T + b``."""
        scale, shift = _bn_affine(self.out_bn)
        return self.out.weight * scale[:, None], self.out.bias * scale + shift


def check_structure(
    structure: dict[str, Tensor] | None, fps_sorted: bool
) -> dict[str, Tensor] | None:
    if structure is not None and not fps_sorted:
        raise ValueError("a precomputed structure needs FPS-ordered input (fps_sorted=True)")
    return structure


def scales_of(st: dict[str, Tensor] | None, name: str, count: int) -> list[Tensor] | None:
    return None if st is None else [st[f"{name}.{i}"] for i in range(count)]


def pair_of(st: dict[str, Tensor] | None, name: str) -> tuple[Tensor, Tensor] | None:
    return None if st is None else (st[f"{name}.idx"], st[f"{name}.w"])
