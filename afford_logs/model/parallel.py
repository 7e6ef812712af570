"""Data-parallel training pieces: the process group from torchrun, synchronised BatchNorm.

``torchrun --nproc-per-node N -m afford_logs.train ...`` (or ``afford-logs train`` under
torchrun) starts N processes with ``RANK`` / ``WORLD_SIZE`` / ``MASTER_ADDR`` set;
:func:`init_from_env` joins them in one process group (gloo on the CPU, nccl on CUDA, one GPU
per local rank). Every rank draws the same global batch and trains on its shard of it;
DistributedDataParallel averages the gradients.

For N processes to train the same network as one process with the same global batch, every
statistic over the batch must be global too: BatchNorm's mean and variance
(:class:`SyncBatchNorm`, which unlike ``torch.nn.SyncBatchNorm`` also runs on the CPU) and the
normalisation of the weighted loss (:func:`all_reduce_sum`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from numpy.typing import NDArray
from torch import Tensor, nn


@dataclass(frozen=True)
class DistContext:
    """Where this process stands: ``rank`` of ``world`` processes, on ``device``."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def enabled(self) -> bool:
        return self.world > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def init_from_env(device: str) -> DistContext:
    """Join the torchrun process group when ``WORLD_SIZE`` > 1; a single process otherwise."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistContext()
    rank = int(os.environ.get("RANK", "0"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if not dist.is_initialized():
        backend = "nccl" if device.startswith("cuda") else "gloo"
        dist.init_process_group(backend=backend)
    global _STATS_GROUP
    # BatchNorm's statistics travel on a group of their own: its all-reduce in the backward
    # pass must not interleave with DistributedDataParallel's gradient buckets on the default
    # group, which issue in an order of their own on each rank
    _STATS_GROUP = dist.new_group(list(range(world)))
    return DistContext(rank=rank, world=world, local_rank=local_rank)


_STATS_GROUP: Any = None


def device_for(name: str, ctx: DistContext) -> torch.device:
    """The torch device of this process: ``name``, one GPU per local rank under torchrun."""
    from afford_logs.model.network import torch_device

    device = torch_device(name)
    if device.type == "cuda" and ctx.enabled:
        torch.cuda.set_device(ctx.local_rank)
        return torch.device("cuda", ctx.local_rank)
    return device


def shutdown(ctx: DistContext) -> None:
    """Leave the process group (a no-op for a single process)."""
    if ctx.enabled and dist.is_initialized():
        dist.destroy_process_group()


def barrier(ctx: DistContext) -> None:
    """Wait until every rank gets here (rank 0 writes a cache, the others then read it)."""
    if ctx.enabled:
        dist.barrier()


def all_reduce_sum(x: Tensor, ctx: DistContext) -> Tensor:
    """Sum ``x`` over ranks, differentiably (the identity for a single process)."""
    if not ctx.enabled:
        return x
    import torch.distributed.nn.functional as dist_fn

    return dist_fn.all_reduce(x)  # type: ignore[no-any-return]


class SyncBatchNorm(nn.modules.batchnorm._BatchNorm):
    """BatchNorm whose training statistics are taken over the whole global batch.

    Sums and sums of squares per channel are all-reduced (differentiably) across the ranks;
    with one process, or in eval mode, it is the ordinary BatchNorm. Any input layout with
    channels in dim 1: (N, C), (N, C, L), (N, C, H, W). Same parameters and buffers as
    ``nn.BatchNorm*d``, so state dicts move freely between the two.
    """

    def _check_input_dim(self, input: Tensor) -> None:
        if input.dim() < 2:
            raise ValueError(f"expected at least 2D input (got {input.dim()}D)")

    def forward(self, x: Tensor) -> Tensor:
        if not (self.training and dist.is_available() and dist.is_initialized()):
            return super().forward(x)
        if dist.get_world_size() == 1:
            return super().forward(x)
        c = x.shape[1]
        dims = [0, *range(2, x.dim())]
        shape = [1, c] + [1] * (x.dim() - 2)
        import torch.distributed.nn.functional as dist_fn

        group = _STATS_GROUP or dist.group.WORLD
        count = x.new_tensor([x.numel() // c])
        first = dist_fn.all_reduce(torch.cat([x.sum(dims), count]), group=group)
        n = first[-1]
        mean = first[:c] / n
        # two passes (mean, then squared deviations): E[x^2] - E[x]^2 loses the variance of
        # features whose mean is large against their spread
        centred = x - mean.view(shape)
        var = dist_fn.all_reduce((centred * centred).sum(dims), group=group) / n  # biased
        if self.track_running_stats and self.running_mean is not None:
            with torch.no_grad():
                m = self.momentum if self.momentum is not None else 0.1
                assert self.running_var is not None and self.num_batches_tracked is not None
                self.running_mean.mul_(1 - m).add_(m * mean.detach())
                self.running_var.mul_(1 - m).add_(m * var.detach() * n / (n - 1).clamp_min(1))
                self.num_batches_tracked.add_(1)
        y = centred * torch.rsqrt(var + self.eps).view(shape)
        if self.affine:
            y = y * self.weight.view(shape) + self.bias.view(shape)
        return y


def convert_sync_batchnorm(module: nn.Module) -> nn.Module:
    """Replace every BatchNorm of ``module`` (in place, recursively) by :class:`SyncBatchNorm`."""
    for name, child in module.named_children():
        if isinstance(child, nn.modules.batchnorm._BatchNorm) and not isinstance(
            child, SyncBatchNorm
        ):
            sync = SyncBatchNorm(
                child.num_features,
                eps=child.eps,
                momentum=child.momentum,
                affine=child.affine,
                track_running_stats=child.track_running_stats,
            )
            sync.load_state_dict(child.state_dict())
            sync.to(next(child.buffers(), torch.empty(0)).device)
            setattr(module, name, sync)
        else:
            convert_sync_batchnorm(child)
    return module


def epoch_batches(
    n: int, batch: int, *, seed: int, epoch: int, ctx: DistContext
) -> list[NDArray[np.int64]]:
    """This rank's batches of one epoch: a ``DistributedSampler`` with ``set_epoch``.

    The global order is the same for every number of processes (torch's permutation seeded by
    seed + epoch); each global batch of ``batch`` clouds is split into ``world`` shards. A last
    global batch of fewer than 2 clouds is dropped (BatchNorm).
    """
    from torch.utils.data import DistributedSampler

    if batch % ctx.world:
        raise ValueError(f"batch {batch} does not split over {ctx.world} processes")
    sampler = DistributedSampler(
        range(n), num_replicas=ctx.world, rank=ctx.rank, shuffle=True, seed=seed
    )
    sampler.set_epoch(epoch)
    local = np.fromiter(iter(sampler), dtype=np.int64)
    size = batch // ctx.world
    out = [local[s : s + size] for s in range(0, len(local), size)]
    if len(out) > 1 and len(out[-1]) * ctx.world < 2:
        out = out[:-1]
    return out
