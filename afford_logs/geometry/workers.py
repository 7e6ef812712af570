"""A frame's geometry (deproject, localize, sample) in worker processes, for infer's pipeline.

The geometry's C libraries hold the GIL while they run (fpsample's farthest point sampling and
pykdtree's queries: 15-25 ms of every frame with three objects, measured as no overlap with a
pure-Python thread), and so does numpy between its calls. On threads of one process the
geometry and the model's forward pass therefore took turns more than they overlapped (1.6 of 2
cores busy, the model's 30 ms stretched to 60-90). In processes of their own the geometry runs
beside the model, the reading and the writing, GIL and all; the model's neighbourhoods of each
crop (:mod:`afford_logs.geometry.neighbours`, pykdtree again) are computed there too, with the
crop, so the model's thread runs torch alone.

:func:`geometry_pool` keeps the worker processes for the life of the interpreter, so that runs
after the first (tests, batch workers, a notebook) do not start them again; they start
("spawn": nothing of this process's threads or torch comes along) as soon as the pool is made,
and import only numpy and the geometry, while the caller loads torch and the model. Frames are
cut in the workers without tracking (:meth:`FrameCropper.locate` ``track=False``);
:class:`GeometryWorkers` hands them back in input order and the caller tracks them (the
tracker's state is its own). The output is the same as the in-process steps': the same code
on the same inputs.
"""

from __future__ import annotations

import atexit
import contextlib
import itertools
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.errors import AffordLogsError
from afford_logs.geometry.crops import FrameCropper
from afford_logs.geometry.localize import LocalizeConfig
from afford_logs.geometry.neighbours import Levels, cloud_structure
from afford_logs.pipeline import in_order
from afford_logs.types import DepthFrame, ObjectCrop, UpSource


@dataclass(frozen=True, eq=False)
class FrameGeometry:
    """One frame cut in a worker, not yet tracked: what infer's model stage needs of it.

    ``crops`` (id 0) have ``rows`` into ``pixel_index``: the depth pixels of the objects'
    points, object after object (not the whole frame's: only those travel back).
    ``centroids`` (K, 3) are the objects' (for the tracker), ``up`` / ``up_source`` the
    frame's "up", ``timings`` the deproject, localize and sample milliseconds.
    """

    crops: list[ObjectCrop]
    pixel_index: NDArray[np.int64]
    centroids: NDArray[np.float32]
    up: NDArray[np.float64]
    up_source: UpSource
    timings: dict[str, float]


def cut_frame(
    cropper: FrameCropper, frame: DepthFrame, *, levels: Levels | None = None
) -> FrameGeometry:
    """Locate (untracked) and sample ``frame`` with ``cropper``: a worker's job. ``levels``:
    also the model's neighbourhoods of each crop (``ObjectCrop.structure``), timed as
    ``sample``."""
    timings: dict[str, float] = {}
    located = cropper.locate(frame, timings, track=False)
    crops = cropper.sample(located, timings)
    if levels is not None:
        t0 = time.perf_counter()
        crops = [replace(c, structure=cloud_structure(c.normalised, levels)) for c in crops]
        timings["sample"] += (time.perf_counter() - t0) * 1e3
    pixels, compact, start = [], [], 0
    for crop in crops:
        pixels.append(located.pixel_index[crop.rows])
        compact.append(replace(crop, rows=np.arange(start, start + len(crop.rows))))
        start += len(crop.rows)
    return FrameGeometry(
        crops=compact,
        pixel_index=np.concatenate(pixels) if pixels else np.zeros(0, np.int64),
        centroids=located.centroids,
        up=located.up,
        up_source=located.up_source,
        timings=timings,
    )


# ---------------------------------------------------------------- in the worker process

_croppers: dict[tuple[LocalizeConfig, int, bool], FrameCropper] = {}
GeometryKey = tuple[LocalizeConfig, int, bool, Levels | None]
"""How a run cuts its frames: the localizer's config, points per crop, whether to map the
samples back to every point, the model's neighbourhood levels (None: the model's own)."""


def _worker_main(frames: Any, results: Any) -> None:
    """A worker: cut each ``(key, frame)`` from the ``frames`` queue, send the answer on the
    ``results`` connection, in order, until None comes. Ctrl-C is the parent's to handle (it
    started this process with SIGINT ignored; set again here in case it was not); one BLAS
    thread for the localizer's small products (as ``one_blas_thread`` in infer)."""
    import signal

    from threadpoolctl import threadpool_limits

    from afford_logs.heap import keep_freed_memory

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threadpool_limits(limits=1, user_api="blas")
    keep_freed_memory()
    prepare_geometry()
    while True:
        job = frames.get()
        if job is None:
            return
        try:
            answer: tuple[str, Any] = ("ok", cut_with_key(*job))
        except Exception as err:  # raised again in the caller, with the frame's context
            answer = ("error", err)
        try:
            results.send(answer)
        except Exception as err:  # the answer would not pickle: say what it was
            results.send(("error", RuntimeError(f"{type(err).__name__}: {err}")))


def prepare_geometry() -> None:
    """Import what the frames will need, before the first one comes."""
    from afford_logs.geometry import localize_image, support  # noqa: F401
    from afford_logs.geometry.kdtree import _openmp_libs

    _openmp_libs()


def cut_with_key(key: GeometryKey, frame: DepthFrame) -> FrameGeometry:
    """Cut ``frame`` as the run that gave ``key`` would (a cropper per key, kept)."""
    config, num_points, map_back, levels = key
    cropper = _croppers.get((config, num_points, map_back))
    if cropper is None:
        cropper = _croppers[(config, num_points, map_back)] = FrameCropper(
            localize=config, num_points=num_points, map_back=map_back
        )
    return cut_frame(cropper, frame, levels=levels)


# ---------------------------------------------------------------- in the caller


class _Worker:
    """One worker process: a queue of frames to it (its feeder thread writes them, so putting
    never blocks), a pipe of answers from it. This process keeps no copy of the pipe's sending
    end, so a worker that dies, even halfway through an answer, is an end of file here, not a
    wait that never ends (concurrent.futures' pool waited forever on such a half answer)."""

    def __init__(self, context: Any) -> None:
        self.frames = context.Queue()
        self.frames.cancel_join_thread()  # exit does not wait on frames a dead worker left
        self.results, sending = context.Pipe(duplex=False)
        self.process = context.Process(
            target=_worker_main, args=(self.frames, sending), name="afford-geometry", daemon=True
        )
        self.process.start()
        sending.close()

    def answer(self) -> FrameGeometry:
        """The next answer, in the order the frames went in; AffordLogsError if it died."""
        from multiprocessing.connection import wait

        wait([self.results, self.process.sentinel])  # whichever comes first
        try:
            kind, value = self.results.recv()  # a whole answer, or EOF once it is gone
        except (EOFError, OSError):
            self.process.join(timeout=1)
            raise _died(f"exit code {self.process.exitcode}") from None
        if kind == "error":
            raise value
        return value  # type: ignore[no-any-return]

    def stop(self) -> None:
        if self.process.is_alive():
            try:
                self.frames.put(None)
            except (OSError, ValueError):
                pass
            self.process.join(timeout=5)
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(timeout=5)
        self.frames.close()
        self.results.close()


class GeometryWorkers:
    """Worker processes that cut frames (:func:`geometry_pool` makes and keeps them)."""

    def __init__(self, processes: int) -> None:
        import multiprocessing

        self.processes = processes
        context = multiprocessing.get_context("spawn")
        # they start with SIGINT ignored, inherited, so that a Ctrl-C while they import is not
        # a traceback from each of them
        with _main_script_hidden(), _sigint_ignored():
            self._workers = [_Worker(context) for _ in range(processes)]
        self._in_flight = 0  # answers not read yet (a run stopped early leaves some)

    def pids(self) -> list[int]:
        return [w.process.pid for w in self._workers if w.process.pid is not None]

    @property
    def broken(self) -> bool:
        """A worker has died (killed, out of memory): a new pool takes over."""
        return any(not w.process.is_alive() for w in self._workers)

    def cut(
        self,
        frames: Iterator[DepthFrame],
        *,
        config: LocalizeConfig,
        num_points: int,
        map_back: bool = True,
        levels: Levels | None = None,
    ) -> Iterator[tuple[DepthFrame, FrameGeometry]]:
        """``(frame, geometry)`` of every frame, in input order, frame k to worker k mod N, at
        most two per worker in flight. The frames go without their colour image and ground
        truth (the geometry does not read them); the caller's frame comes back as it was.
        ``levels``: the model's (``Predictor.neighbourhood_levels``), for its neighbourhoods to
        come with the crops. One run at a time per pool."""
        key: GeometryKey = (config, num_points, map_back, levels)
        turn = itertools.count()  # frame k goes to worker k mod N

        def send(frame: DepthFrame) -> _Worker:
            worker = self._workers[next(turn) % self.processes]
            worker.frames.put((key, replace(frame, color=None, ground_truth=None)))
            return worker

        yield from in_order(
            frames, send, _Worker.answer, window=2 * self.processes, abandon=self._drain
        )

    def _drain(self, due: list[_Worker]) -> None:
        """Read (and drop) the answers still due (a run stopped early, or a worker failed), so
        the next run's come in order; a pool whose worker has died is left for
        :func:`geometry_pool` to replace."""
        for worker in due:
            try:
                worker.answer()
            except Exception:  # its error was this run's, or the worker is gone
                if self.broken:
                    return

    def close(self) -> None:
        for worker in self._workers:
            worker.stop()


@contextlib.contextmanager
def _main_script_hidden() -> Iterator[None]:
    """Start processes without the caller's ``__main__`` script: a spawned process runs the
    parent's main script again (as ``__mp_main__``) unless it is hidden, and a user's script
    that calls ``infer_recording`` at its top level, without ``if __name__ == "__main__":``,
    would then run a second time in every worker (and fail there). The workers need nothing
    of it: their code is afford-logs'. A main run as a module (``python -m``) is imported by
    name and is left alone."""
    import sys

    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if main is None or path is None or getattr(main, "__spec__", None) is not None:
        yield
        return
    del main.__file__
    try:
        yield
    finally:
        main.__file__ = path


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored in this process for the block (from the main thread only: elsewhere a
    signal handler cannot be set, and the workers set it themselves once started)."""
    import signal

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)


def _died(how: str) -> AffordLogsError:
    return AffordLogsError(
        f"infer's geometry worker process died ({how}); run again (a new one starts), or "
        "with fewer processes beside it if the machine ran out of memory"
    )


_pools: dict[int, GeometryWorkers] = {}
_lock = threading.Lock()


def geometry_pool(processes: int) -> GeometryWorkers:
    """The interpreter's pool of ``processes`` geometry workers, started on first use (and
    again when one of its workers has died)."""
    with _lock:
        pool = _pools.get(processes)
        if pool is not None and pool.broken:
            pool.close()
            pool = None
        if pool is None:
            pool = _pools[processes] = GeometryWorkers(processes)
        return pool


@atexit.register
def close_pools() -> None:
    """Stop every geometry worker (waiting for their frames in flight); the next pipelined
    infer starts new ones. Runs at exit."""
    with _lock:
        for pool in _pools.values():
            pool.close()
        _pools.clear()


def default_processes() -> int:
    """Geometry workers infer's pipeline uses: two where there is a second core (on 2 cores
    two gave 15.1-15.7 frames/s against 13.9-14.7 with one: a frame's geometry, 55 ms, is
    longer than the rest of its work), else none (the geometry then runs on threads of the
    calling process)."""
    import os

    return 2 if (os.cpu_count() or 1) >= 2 else 0
