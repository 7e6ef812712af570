"""Limit the CPU threads torch uses in this process (one ``batch`` worker per CPU it holds)."""

from __future__ import annotations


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
