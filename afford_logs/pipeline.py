"""Run the steps of a per-frame job side by side: one thread per stage, bounded queues.

``staged(items, [f, g])`` yields ``g(f(item))`` for every item, in input order, while the
next items are already being read (``next(items)`` runs on a thread of its own), through ``f``
and through ``g``: reading a bag, the geometry of a frame and the model's forward pass overlap
with each other and with the consumer (which writes). Each stage is one thread, so a stage
that keeps state from item to item (the object tracker) sees the items in order. The work
must release the GIL to overlap (numpy, open3d, fpsample, torch and zlib/lz4 do for the bulk
of theirs); pure-Python work only interleaves.

Queues hold at most ``depth`` items between stages, so memory stays flat however long the
stream is. An exception in a stage is raised in the consumer, as it is, at the item where it
happened. When the consumer stops early (``--max-frames`` reached, an error in the writer,
Ctrl-C) the stages are told to stop and are joined before the generator returns, so nothing
still reads a file that the caller is about to close.
"""

from __future__ import annotations

import queue
import threading
from collections import deque
from collections.abc import Callable, Generator, Iterable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, TypeVar

_T = TypeVar("_T")
_U = TypeVar("_U")
_H = TypeVar("_H")  # a handle on work started elsewhere

_END = object()  # the end of the stream, passed down the queues
_POLL_S = 0.1  # how often a blocked stage looks at the stop flag
_JOIN_S = 30.0  # a stage finishing its current item (one forward pass, one frame read)


class _Failure:
    """An exception raised by a stage, carried down to the consumer in order."""

    def __init__(self, error: BaseException) -> None:
        self.error = error


def _put(q: queue.Queue[Any], item: Any, stop: threading.Event) -> bool:
    """Put ``item`` into ``q`` unless the pipeline stops first; return whether it went in."""
    while not stop.is_set():
        try:
            q.put(item, timeout=_POLL_S)
            return True
        except queue.Full:
            continue
    return False


def _get(q: queue.Queue[Any], stop: threading.Event) -> Any:
    while not stop.is_set():
        try:
            return q.get(timeout=_POLL_S)
        except queue.Empty:
            continue
    return _END


def _source(items: Iterator[Any], out: queue.Queue[Any], stop: threading.Event) -> None:
    try:
        for item in items:
            if not _put(out, item, stop):
                return
    except BaseException as err:  # carried to the consumer, which raises it
        _put(out, _Failure(err), stop)
        return
    finally:  # a generator stopped early cleans up here, on this thread, not when collected
        close = getattr(items, "close", None)
        if close is not None:
            close()
    _put(out, _END, stop)


def _stage(
    fn: Callable[[Any], Any], src: queue.Queue[Any], out: queue.Queue[Any], stop: threading.Event
) -> None:
    while True:
        item = _get(src, stop)
        if item is _END or isinstance(item, _Failure):
            _put(out, item, stop)
            return
        try:
            result = fn(item)
        except BaseException as err:  # carried to the consumer, which raises it
            _put(out, _Failure(err), stop)
            return
        if not _put(out, result, stop):
            return


def staged(
    items: Iterable[Any], stages: Sequence[Callable[[Any], Any]], *, depth: int = 2
) -> Generator[Any, None, None]:
    """Yield each item of ``items`` passed through every function of ``stages``, in order.

    ``next(items)`` and each stage run on a thread of their own (see the module docstring);
    with no stages the items are only read ahead. ``depth`` (>= 1): items waiting between
    two stages.
    """
    if depth < 1:
        raise ValueError(f"depth must be >= 1, got {depth}")
    stop = threading.Event()
    queues: list[queue.Queue[Any]] = [queue.Queue(maxsize=depth) for _ in range(len(stages) + 1)]
    threads = [
        threading.Thread(
            target=_source, args=(iter(items), queues[0], stop), name="afford-read", daemon=True
        )
    ]
    for i, fn in enumerate(stages):
        threads.append(
            threading.Thread(
                target=_stage,
                args=(fn, queues[i], queues[i + 1], stop),
                name=f"afford-stage{i + 1}",
                daemon=True,
            )
        )
    for t in threads:
        t.start()
    try:
        while True:
            item = queues[-1].get()  # interruptible: Ctrl-C lands here in the main thread
            if item is _END:
                return
            if isinstance(item, _Failure):
                raise item.error
            yield item
    finally:
        stop.set()
        for t in threads:
            t.join(timeout=_JOIN_S)


def in_order(
    items: Iterable[_T],
    start: Callable[[_T], _H],
    finish: Callable[[_H], _U],
    *,
    window: int,
    abandon: Callable[[list[_H]], None],
) -> Iterator[tuple[_T, _U]]:
    """Yield ``(item, finish(start(item)))`` in input order, at most ``window`` items started
    and not yet finished: ``start`` hands an item to work elsewhere (a thread pool, a worker
    process) and returns its handle, ``finish`` waits for that handle's answer. When the
    consumer stops early, or ``finish`` raises, ``abandon`` gets the handles still due."""
    pending: deque[tuple[_T, _H]] = deque()
    try:
        for item in items:
            pending.append((item, start(item)))
            if len(pending) >= window:
                done, handle = pending.popleft()
                yield done, finish(handle)
        while pending:
            done, handle = pending.popleft()
            yield done, finish(handle)
    finally:
        if pending:
            abandon([handle for _, handle in pending])


def ordered_map(
    fn: Callable[[_T], _U], items: Iterator[_T], *, workers: int
) -> Iterator[tuple[_T, _U]]:
    """Yield ``(item, fn(item))`` in input order, ``fn`` running on ``workers`` threads.

    For stateless work on independent items (a frame's point cloud): several items are in
    flight at once, at most ``2 * workers``. ``workers`` 0 runs ``fn`` on the calling thread.
    """
    if workers <= 0:
        for item in items:
            yield item, fn(item)
        return
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="afford-map") as pool:

        def cancel(futures: list[Future[_U]]) -> None:
            for fut in futures:
                fut.cancel()

        yield from in_order(
            items,
            lambda item: pool.submit(fn, item),
            Future.result,
            window=2 * workers,
            abandon=cancel,
        )
