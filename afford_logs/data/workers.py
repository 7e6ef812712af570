"""Make a generator's items in chunks, here or in spawned worker processes, in index order.

The synthetic dataset generators (:mod:`afford_logs.data.datasets` for shapes,
:mod:`afford_logs.data.scan` for scenes) make each item from its index and the seed alone, so
their output is the same for any number of workers; this is the one place that hands the
chunks out, keeps the order and stops the workers when the consumer stops early (an error,
Ctrl-C).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


def map_chunks(
    fn: Callable[[list[int]], list[T]],
    count: int,
    *,
    chunk: int,
    workers: int,
    desc: str,
    unit: str,
    progress: bool,
) -> Iterator[tuple[int, T]]:
    """Yield ``(index, item)`` for the indices 0 .. ``count`` - 1, in order.

    ``fn`` makes the items of a chunk of ``chunk`` consecutive indices, one per index; it runs
    here (``workers=1``) or in ``workers`` spawned processes, so it must pickle (a module-level
    function or a ``functools.partial`` of one). A progress bar of ``count`` ``unit``s.
    """
    from tqdm import tqdm

    chunks = [list(range(a, min(a + chunk, count))) for a in range(0, count, chunk)]
    results: Iterable[list[T]]
    executor = None
    if workers == 1:
        results = (fn(c) for c in chunks)
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        executor = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"))
        results = executor.map(fn, chunks)
    with tqdm(total=count, desc=desc, unit=unit, disable=not progress) as bar:
        try:
            for indices, items in zip(chunks, results, strict=True):
                yield from zip(indices, items, strict=True)
                bar.update(len(indices))
        finally:
            if executor is not None:
                executor.shutdown(cancel_futures=True)
