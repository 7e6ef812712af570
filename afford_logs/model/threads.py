"""Limit the CPU threads torch uses in this process (one ``batch`` worker per CPU it holds),
and the BLAS library's threads while the localizer runs."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator


def limit_threads(n: int) -> int:
    """Use at most ``n`` intra-op threads in torch; return the count torch now reports.

    N workers on N cores each running torch with N threads oversubscribe the machine and run
    slower together than one alone; each worker keeps to the CPUs the scheduler gave it.
    """
    import torch

    torch.set_num_threads(max(1, int(n)))
    return int(torch.get_num_threads())


def torch_threads() -> int:
    """Return the intra-op threads torch uses now."""
    import torch

    return int(torch.get_num_threads())


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """Run the block with one BLAS thread in every BLAS library loaded (threadpoolctl).

    The localizer's products are small ((N, 3) @ (3,)): OpenBLAS wakes a thread per core for
    each, and they spin against the process's other work (export of 100 frames: 22 s of CPU
    with them, 13 s without, for the same 13 s of wall time on two cores).
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield
