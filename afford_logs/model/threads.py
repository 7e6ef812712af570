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


def limit_kdtree_threads(n: int) -> int:
    """Use at most ``n`` OpenMP threads in pykdtree's queries (the map back, the model's
    neighbourhoods); return the count it now has (1 where its build has no OpenMP).

    pykdtree brings its own OpenMP runtime, apart from torch's, so ``torch.set_num_threads``
    does not bound it, and it starts a thread per core: a ``batch`` worker holding one CPU
    would query on every core, taking the CPUs of the workers beside it, and infer's geometry
    thread would spin against its model thread. Loads pykdtree.
    """
    from pykdtree import kdtree  # noqa: F401  (loads its OpenMP runtime)
    from threadpoolctl import ThreadpoolController

    libs = [c for c in ThreadpoolController().lib_controllers if "pykdtree" in c.filepath]
    for lib in libs:
        lib.set_num_threads(max(1, int(n)))
    return min((int(lib.num_threads) for lib in libs), default=1)


def kdtree_threads() -> int:
    """Return the OpenMP threads pykdtree's queries use now (1 where it has no OpenMP)."""
    from pykdtree import kdtree  # noqa: F401
    from threadpoolctl import ThreadpoolController

    libs = [c for c in ThreadpoolController().lib_controllers if "pykdtree" in c.filepath]
    return min((int(lib.num_threads) for lib in libs), default=1)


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
