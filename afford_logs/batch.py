"""``batch``: ``infer`` over many recordings on a Ray cluster, one manifest row per recording.

A fleet produces recordings faster than one ``infer`` at a time can follow. Here each Ray actor
(:class:`afford_logs.batch_worker.InferWorker`) holds ``cpus_per_worker`` CPUs and as many
threads, loads the model once and runs :func:`afford_logs.infer.infer_recording` (the function
``infer`` runs) for one recording after another; the driver hands the next recording to
whichever worker is free. When none is left to start, a free worker of one CPU is lent to a
running recording instead: it cuts and predicts frames that the recording's worker sends it,
while that worker reads, tracks and writes them in order (so the output is the same), and
the last, or the only, long recordings do not run on one worker while the others wait.
Without an address the driver starts a local cluster sized to the workers and stops it at the
end; with one it joins an existing cluster (``ray start --head``; ``auto`` or
``ray://host:10001``) and leaves it running. Sources and outputs are paths that every node
reads and writes at the same place (a shared filesystem); object stores are not handled.

One recording that fails (corrupt, no depth stream) is recorded in the manifest and the others
go on. Outputs are written by ``infer_recording`` under a temporary name and renamed when
complete; on Ctrl-C the workers are killed, their temporary files removed, the manifest written
with the unfinished recordings marked, and KeyboardInterrupt raised again.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import signal
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from afford_logs.batch_worker import (
    CONTROL,
    FRAME_REPORT_S,
    HELPER_FRAMES,
    BatchItem,
    FrameCounter,
    InferWorker,
    ManifestRow,
    Status,
    actor_key,
)
from afford_logs.errors import CheckpointError, ConfigError, OutputError, RecordingError
from afford_logs.labels import parse_labels

MANIFEST_NAME = "manifest.jsonl"
OUTPUT_SUFFIX = "-afford"
RECORDING_SUFFIXES = (".bag", ".db3", ".mcap")  # the containers `info` opens (io.containers)
# Result rows, and the frames helpers cut: each holds HELPER_FRAMES at a time, of about 8 MiB
# at most (a 1280x720 depth image in float32, 3.7 MB, and its answer).
_LOCAL_OBJECT_STORE_BYTES = 128 * 1024**2
_HELPED_FRAME_BYTES = 8 * 1024**2
# Helpers one running recording can use: its worker still reads, tracks and writes every frame
# (about a third of a frame's work on one CPU), so it keeps 2-3 helpers busy, not more.
HELPERS_PER_RECORDING = 3


@dataclass
class BatchSummary:
    """What a batch run did: the rows in input order, the manifest path, the cluster used."""

    rows: list[ManifestRow]
    manifest: Path
    workers: int
    cluster: str
    wall_s: float

    def count(self, status: Status) -> int:
        return sum(r.status is status for r in self.rows)

    @property
    def failed(self) -> list[ManifestRow]:
        return [r for r in self.rows if r.status is Status.FAILED]

    @property
    def frames(self) -> int:
        return sum(r.frames for r in self.rows if r.status is Status.OK)


# ------------------------------------------------------------------ finding recordings


def find_recordings(
    *, sources: Sequence[str | Path], exclude: Sequence[str | Path] = ()
) -> list[Path]:
    """Return every recording under ``sources`` (absolute, sorted, without duplicates).

    A file is taken as given; a folder is searched recursively for ``.bag``, ``.db3`` and
    ``.mcap`` files, and a folder holding ``metadata.yaml`` is one rosbag2 recording (its
    storage files are not searched on their own). Hidden files and folders (temporary outputs
    are ``.*.partial``) and everything under ``exclude`` (the output folder) are left out.
    Raises RecordingError for a source that does not exist.
    """
    skip = {Path(p).resolve() for p in exclude}
    found: dict[Path, None] = {}
    for src in sources:
        path = Path(src).resolve()
        if not path.exists():
            raise RecordingError(f"source {src} does not exist")
        if path.is_file() or (path / "metadata.yaml").is_file():
            found[path] = None
            continue
        for root, dirs, files in os.walk(path):
            here = Path(root)
            keep = []
            for d in sorted(dirs):
                sub = here / d
                if d.startswith(".") or sub in skip:
                    continue
                if (sub / "metadata.yaml").is_file():
                    found[sub] = None
                else:
                    keep.append(d)
            dirs[:] = keep
            for name in sorted(files):
                if not name.startswith(".") and Path(name).suffix.lower() in RECORDING_SUFFIXES:
                    found[here / name] = None
    return sorted(found)


def plan_items(*, recordings: Sequence[Path], out_dir: Path, rrd: bool = False) -> list[BatchItem]:
    """Name each recording's outputs ``OUT_DIR/<name>-afford.mcap`` (and ``.rrd``).

    ``<name>`` is the file's stem or the rosbag2 folder's name. Two recordings with the same
    name would write the same output: ConfigError names both.
    """
    items: list[BatchItem] = []
    by_name: dict[str, Path] = {}
    for src in recordings:
        name = src.name if src.is_dir() else src.stem
        if name in by_name:
            raise ConfigError(
                f"recordings {by_name[name]} and {src} would both write {name}{OUTPUT_SUFFIX}.mcap;"
                " rename one or run them in separate batches with different -o folders"
            )
        by_name[name] = src
        base = out_dir / f"{name}{OUTPUT_SUFFIX}"
        items.append(
            BatchItem(
                src=src,
                dst=base.with_suffix(".mcap"),
                rrd=base.with_suffix(".rrd") if rrd else None,
            )
        )
    return items


@dataclass
class RaySession:
    """A connection to Ray: ``started`` when this process started the (local) cluster,
    ``joined`` when it connected to a running one, neither when it reuses a connection."""

    started: bool
    description: str
    joined: bool = False
    temp_dir: Path | None = None

    def close(self) -> None:
        """Stop the cluster this process started (and remove its log folder), or disconnect
        from the one it joined, which keeps running."""
        if not (self.started or self.joined):
            return
        import ray

        ray.shutdown()
        if self.temp_dir is not None:
            shutil.rmtree(self.temp_dir, ignore_errors=True)
        self.started = self.joined = False


def connect_ray(*, address: str | None = None, num_cpus: int | None = None) -> RaySession:
    """Join a running cluster (``address``), reuse this process's connection, or start one.

    A local cluster gets ``num_cpus`` CPUs, no dashboard, a small object store and its logs in
    a temporary folder that :meth:`RaySession.close` removes; usage statistics stay off.
    Raises ConfigError when the cluster at ``address`` cannot be reached.
    """
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    if ray.is_initialized():
        cpus = int(ray.cluster_resources().get("CPU", 0))
        return RaySession(started=False, description=f"this process's Ray cluster, {cpus} CPUs")
    if address is not None:
        _check_reachable(address)
        try:
            ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as err:
            raise ConfigError(
                f"cannot join the Ray cluster at --address {address}: {str(err).rstrip('.')}; "
                "start one with `ray start --head` or leave --address out for a local cluster"
            ) from err
        cpus = int(ray.cluster_resources().get("CPU", 0))
        return RaySession(
            started=False, joined=True, description=f"Ray cluster at {address}, {cpus} CPUs"
        )
    temp_dir = Path(tempfile.mkdtemp(prefix="afford-ray-"))
    try:
        ray.init(
            address="local",  # a new cluster even when `ray start` runs on this machine
            num_cpus=num_cpus,
            include_dashboard=False,
            object_store_memory=_LOCAL_OBJECT_STORE_BYTES
            + (num_cpus or os.cpu_count() or 1) * HELPER_FRAMES * _HELPED_FRAME_BYTES,
            logging_level=logging.WARNING,
            log_to_driver=False,
            _temp_dir=str(temp_dir),
        )
    except BaseException:  # Ctrl-C or a failed start: leave no half-started cluster behind
        ray.shutdown()
        shutil.rmtree(temp_dir, ignore_errors=True)
        raise
    cpus = int(ray.cluster_resources().get("CPU", 0))  # num_cpus, or what Ray found
    return RaySession(
        started=True, description=f"local Ray cluster, {cpus} CPUs", temp_dir=temp_dir
    )


def _check_reachable(address: str) -> None:
    """Fail fast on ``HOST:PORT`` / ``ray://HOST:PORT`` with nothing listening: ray.init would
    retry for minutes. ``auto`` (the cluster started on this machine) is left to Ray."""
    import socket

    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=5).close()
    except OSError as err:
        raise ConfigError(
            f"cannot reach the Ray cluster at --address {address} ({err}); start it with "
            "`ray start --head` there, or leave --address out for a local cluster"
        ) from err


# ------------------------------------------------------------------ the driver


def run_batch(
    *,
    sources: Sequence[str | Path],
    out_dir: str | Path,
    labels: str | Sequence[str],
    model: str | Path | None = None,
    workers: int | None = None,
    address: str | None = None,
    resume: bool = False,
    force: bool = False,
    rrd: bool = False,
    stride: int = 1,
    max_frames: int | None = None,
    cpus_per_worker: int = 1,
    device: str = "cpu",
    runtime: str = "auto",
    progress: bool = True,
) -> BatchSummary:
    """Run ``infer`` on every recording under ``sources`` on Ray; write ``OUT_DIR/manifest.jsonl``.

    ``workers`` actors of ``cpus_per_worker`` CPUs each (default: as many as the local machine
    or the cluster at ``address`` has CPUs for, and no more than can work: one per recording
    and ``HELPERS_PER_RECORDING`` more for workers of one CPU on the CPU, else one per
    recording). Once every recording has started, a free worker of one CPU is lent to a running
    one and cuts and predicts some of its frames (the output is the same). ``runtime``: what
    runs the model in the workers (auto: the numpy student where it runs the checkpoint, so a
    worker starts without importing torch; see
    :func:`afford_logs.model.runtime.load_inference_predictor`). ``resume`` skips
    recordings whose output exists and passes
    :func:`afford_logs.io.infer_output.check_infer_output` (others run again and replace it);
    ``force`` overwrites outputs. Without either, existing outputs are a ConfigError before
    anything starts. Failed recordings are rows with status ``failed``, not exceptions: see
    :attr:`BatchSummary.failed`. Raises LabelError, CheckpointError, RecordingError (a source
    missing), ConfigError (bad options, name clash, cluster unreachable), OutputError.
    """
    started, began = time.perf_counter(), time.time()
    query = parse_labels(labels if isinstance(labels, str) else list(labels))
    _check_options(
        workers=workers,
        cpus_per_worker=cpus_per_worker,
        stride=stride,
        max_frames=max_frames,
        resume=resume,
        force=force,
        model=model,
    )
    out = Path(out_dir).resolve()
    items = _plan(sources=sources, out_dir=out_dir, out=out, rrd=rrd, resume=resume, force=force)
    texts = _label_embeddings(model, query, runtime=runtime, device=device)
    out.mkdir(parents=True, exist_ok=True)

    local_workers = workers or os.cpu_count() or 1
    session = connect_ray(
        address=address, num_cpus=None if address else local_workers * cpus_per_worker
    )
    rows: dict[int, ManifestRow] = {}
    pool: _WorkerPool | None = None
    try:
        import ray

        n_workers = _worker_count(ray, workers, cpus_per_worker, len(items), device=device)
        worker_options = {
            "labels": query,
            "model": str(Path(model).resolve()) if model is not None else None,
            "device": device,
            "runtime": runtime,
            "embeddings": texts,
            "stride": stride,
            "max_frames": max_frames,
            "threads": cpus_per_worker,
            "warm": not resume,  # --resume may skip all: the model loads when first needed
        }
        pool = _WorkerPool(ray, n_workers, cpus_per_worker, worker_options, count_frames=progress)
        _dispatch(pool, items, rows, resume=resume, force=force, progress=progress)
    except KeyboardInterrupt:
        with _sigint_ignored():
            if pool is not None:
                pool.kill()  # first: a killed worker writes no more
            _remove_partials(items)
            _mark_unfinished(
                items, rows, began=began, labels=query, stride=stride, max_frames=max_frames
            )
            _write_manifest(out / MANIFEST_NAME, items, rows)
        raise
    finally:
        with _sigint_ignored():
            if pool is not None:
                pool.kill()
            session.close()
    manifest = _write_manifest(out / MANIFEST_NAME, items, rows)
    return BatchSummary(
        rows=[rows[k] for k in range(len(items))],
        manifest=manifest,
        workers=n_workers,
        cluster=session.description,
        wall_s=time.perf_counter() - started,
    )


def _label_embeddings(
    model: str | Path | None, query: Sequence[str], *, runtime: str, device: str
) -> dict[str, Any] | None:
    """Embeddings of the labels the checkpoint does not cache, encoded here once, for the
    workers; None when there are none (or the workers run the torch model, which encodes its
    own). A worker of the numpy model then never imports torch or loads the text encoder:
    1.5-2 s and a few hundred MB per worker, for every worker of the cluster."""
    if runtime == "torch" or device != "cpu":
        return None
    from afford_logs.model.numpy_student import load_numpy_predictor

    predictor, _ = load_numpy_predictor(model)
    missing = predictor.missing(query) if predictor is not None else []
    if predictor is None or not missing:
        return None
    return dict(zip(missing, predictor.embed(missing), strict=True))


def _check_options(
    *,
    workers: int | None,
    cpus_per_worker: int,
    stride: int,
    max_frames: int | None,
    resume: bool,
    force: bool,
    model: str | Path | None,
) -> None:
    """Raise ConfigError (CheckpointError for a missing model) for options batch cannot run."""
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    if cpus_per_worker < 1:
        raise ConfigError(f"--cpus-per-worker must be >= 1, got {cpus_per_worker}")
    if stride < 1 or (max_frames is not None and max_frames < 1):
        raise ConfigError(f"--stride and --max-frames must be >= 1, got {stride} and {max_frames}")
    if resume and force:
        raise ConfigError("--resume keeps complete outputs and --force overwrites them: pick one")
    if model is not None and not Path(model).is_file():
        raise CheckpointError(f"checkpoint {model} does not exist")


def _plan(
    *,
    sources: Sequence[str | Path],
    out_dir: str | Path,
    out: Path,
    rrd: bool,
    resume: bool,
    force: bool,
) -> list[BatchItem]:
    """Find the recordings under ``sources`` and plan one output each in ``out`` (resolved).

    Raises OutputError (``out`` is a file), ConfigError (a source inside ``out``, outputs that
    exist without --resume or --force), RecordingError (no recordings).
    """
    if out.exists() and not out.is_dir():
        raise OutputError(f"-o {out_dir} is a file; batch writes a folder of outputs")
    for src in sources:
        path = Path(src).resolve()
        if path == out or out in path.parents:
            raise ConfigError(
                f"source {src} is the output folder -o {out_dir} or inside it: outputs would be "
                "read as recordings next time; choose an output folder outside the sources"
            )
    recordings = find_recordings(sources=sources, exclude=[out])
    if not recordings:
        raise RecordingError(
            f"no recordings found in {', '.join(map(str, sources))}: expected .bag, .db3 or "
            ".mcap files or rosbag2 folders (with metadata.yaml)"
        )
    items = plan_items(recordings=recordings, out_dir=out, rrd=rrd)
    existing = [i.dst for i in items if i.dst.exists()]
    if existing and not (resume or force):
        raise ConfigError(
            f"{len(existing)} of {len(items)} outputs already exist in {out} (first: "
            f"{existing[0].name}); pass --resume to skip the complete ones or --force to "
            "overwrite them"
        )
    return items


def can_help(cpus_per_worker: int, device: str) -> bool:
    """Whether workers of this kind take helpers (and so may outnumber the recordings)."""
    return cpus_per_worker == 1 and device == "cpu"


def _worker_count(
    ray: Any, workers: int | None, cpus_per_worker: int, n_items: int, *, device: str = "cpu"
) -> int:
    """Workers to start: as asked, or all the cluster's CPUs hold, and no more than can work.
    Workers of one CPU beyond one per recording help the running ones
    (:meth:`_WorkerPool.lend_idle`), up to ``HELPERS_PER_RECORDING`` each; larger ones run
    infer's own pipeline, which takes no helpers (nor do workers on a GPU), so there are never
    more of them than recordings."""
    fit = int(ray.cluster_resources().get("CPU", 0)) // cpus_per_worker
    if fit < 1:
        raise ConfigError(
            f"the Ray cluster has no room for a worker of {cpus_per_worker} CPUs "
            f"({ray.cluster_resources().get('CPU', 0)} CPUs in all)"
        )
    # More workers than the cluster has CPUs for would wait for resources that never come.
    useful = n_items * (1 + HELPERS_PER_RECORDING if can_help(cpus_per_worker, device) else 1)
    return max(1, min(workers or fit, fit, useful))


class _WorkerPool:
    """The InferWorker actors of a run; a worker whose process dies is replaced by a fresh one."""

    def __init__(
        self, ray: Any, n: int, cpus: int, options: dict[str, Any], *, count_frames: bool = True
    ) -> None:
        self.ray = ray
        # the frame counter feeds the progress bar only: without one, no actor (a process of
        # its own starting beside the workers) and no reports from the workers
        self.counter = ray.remote(num_cpus=0)(FrameCounter).remote() if count_frames else None
        # add_helper in a group of its own: it must reach a worker while its run goes on
        self._cls = ray.remote(concurrency_groups={CONTROL: 1})(InferWorker).options(
            num_cpus=cpus, max_restarts=0
        )
        self._options = options
        # a worker of one thread on the CPU runs a recording in turn and can take helpers for
        # it (on a GPU the model is not what a recording waits for, and each helper would hold
        # a copy of it in the GPU's memory)
        self.can_help = can_help(cpus, str(options.get("device", "cpu")))
        self.idle = [self._new() for _ in range(n)]
        self.busy: dict[Any, tuple[Any, int]] = {}  # ObjectRef -> (actor, item index)
        self.lent: dict[Any, list[Any]] = {}  # ObjectRef of a run -> the workers helping it

    def _new(self) -> Any:
        return self._cls.remote(counter=self.counter, **self._options)

    def submit(self, index: int, item: BatchItem, *, resume: bool, force: bool) -> None:
        actor = self.idle.pop()
        self.busy[actor.run.remote(item, resume=resume, force=force)] = (actor, index)

    def lend_idle(self) -> None:
        """Lend each idle worker to the running recording with the fewest helpers (up to
        ``HELPERS_PER_RECORDING``): with no recording left to start, it cuts and predicts
        frames of one that runs (the longest recordings, started last, no longer keep one
        worker busy while the others wait)."""
        if not self.can_help or not self.busy:
            return
        while self.idle:
            ref = min(self.busy, key=lambda r: len(self.lent.get(r, [])))
            if len(self.lent.get(ref, [])) >= HELPERS_PER_RECORDING:
                return  # every running recording has all the helpers it can use
            helper = self.idle.pop()
            self.lent.setdefault(ref, []).append(helper)
            actor, _ = self.busy[ref]
            actor.add_helper.options(concurrency_group=CONTROL).remote(helper)

    def wait(self, timeout_s: float) -> list[tuple[int, ManifestRow | None, str | None]]:
        """Return (index, row, None) per finished run, or (index, None, error) for a crash."""
        ready, _ = self.ray.wait(list(self.busy), num_returns=1, timeout=timeout_s)
        done: list[tuple[int, ManifestRow | None, str | None]] = []
        for ref in ready:
            actor, index = self.busy.pop(ref)
            helpers = self.lent.pop(ref, [])
            try:
                row = self.ray.get(ref)
            except self.ray.exceptions.RayError as err:
                # The process died (segfault, out of memory, node lost): a fresh worker takes
                # its place so the rest of the batch does not inherit the failure.
                self.ray.kill(actor)
                self.idle.append(self._new())
                self.idle.extend(helpers)
                done.append((index, None, _one_line(err)))
                continue
            # the run has taken all their answers; one that failed it (died, stalled) is not
            # lent again
            failed = set(row.failed_helpers)
            for helper in helpers:
                if actor_key(helper) in failed:
                    self._kill(helper)
                else:
                    self.idle.append(helper)
            self.idle.append(actor)
            done.append((index, row, None))
        return done

    def _kill(self, actor: Any) -> None:
        try:
            self.ray.kill(actor)
        except self.ray.exceptions.RayError:
            pass  # already gone with its node: nothing left to stop

    def frames(self) -> int:
        if self.counter is None:
            return 0
        return int(self.ray.get(self.counter.total.remote()))

    def kill(self) -> None:
        """Kill every worker and wait (briefly) until their running calls have ended."""
        actors = [a for a, _ in self.busy.values()] + self.idle
        actors += [h for helpers in self.lent.values() for h in helpers]
        if self.counter is not None:
            actors.append(self.counter)
        for actor in actors:
            self._kill(actor)
        if self.busy:
            self.ray.wait(list(self.busy), num_returns=len(self.busy), timeout=30)
        self.idle, self.busy, self.lent, self.counter = [], {}, {}, None


def _dispatch(
    pool: _WorkerPool,
    items: Sequence[BatchItem],
    rows: dict[int, ManifestRow],
    *,
    resume: bool,
    force: bool,
    progress: bool,
) -> None:
    """Hand each recording to the next free worker until all have a row, the largest first;
    show progress."""
    from tqdm import tqdm

    todo = largest_first(items)[::-1]  # popped from the end
    bar = tqdm(total=len(items), unit="rec", desc="batch", disable=not progress)
    failed = 0
    shown = (-1, -1)
    try:
        while todo or pool.busy:
            while todo and pool.idle:
                index = todo.pop()
                pool.submit(index, items[index], resume=resume, force=force)
            if not todo:
                pool.lend_idle()
            for index, row, crash in pool.wait(timeout_s=FRAME_REPORT_S):
                if row is None:
                    row = ManifestRow(
                        source=str(items[index].src),
                        output=str(items[index].dst),
                        rrd=str(items[index].rrd) if items[index].rrd else None,
                        status=Status.FAILED,
                        error=f"the worker process died while running it: {crash}",
                    )
                rows[index] = row
                failed += row.status is Status.FAILED
                bar.update(1)
            if progress and shown != (now := (pool.frames(), failed)):
                bar.set_postfix(frames=now[0], failed=failed)
                shown = now
    finally:
        bar.close()


def largest_first(items: Sequence[BatchItem]) -> list[int]:
    """Indices of ``items`` by the size of their source on disk, largest first (a rosbag2 folder:
    its files together; ties, and sources that cannot be read, in input order).

    Workers take the next recording when free: started last, a long recording would keep one
    worker busy while the others stand idle at the end of the batch (longest first is the
    classic rule for that); its size stands in for its length.
    """

    def size(path: Path) -> int:
        try:
            if path.is_dir():
                return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
            return path.stat().st_size
        except OSError:
            return 0

    sizes = [size(item.src) for item in items]
    return sorted(range(len(items)), key=lambda i: -sizes[i])


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split())[:500] or type(err).__name__


@contextmanager
def _sigint_ignored() -> Iterator[None]:
    """Let cleanup finish when Ctrl-C is pressed again (main thread only)."""
    try:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread: signals go elsewhere anyway
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _remove_partials(items: Sequence[BatchItem]) -> None:
    """Delete the temporary files (``.<name>.<id>.partial``) killed workers left behind."""
    from afford_logs.atomic import remove_leftovers

    for item in items:
        for final in (item.dst, item.rrd):
            if final is not None:
                remove_leftovers(final)


def _mark_unfinished(
    items: Sequence[BatchItem],
    rows: dict[int, ManifestRow],
    *,
    began: float,
    labels: Sequence[str],
    stride: int,
    max_frames: int | None,
) -> None:
    """Rows for the recordings whose row never came back, once the workers are dead: failed,
    or ok where the output is in place, written since the run ``began`` (Unix time) and
    complete (a worker renamed it just before Ctrl-C, its row still on the way)."""
    from afford_logs.io.infer_output import check_infer_output

    for index, item in enumerate(items):
        if index in rows:
            continue
        row = ManifestRow(
            source=str(item.src),
            output=str(item.dst),
            rrd=str(item.rrd) if item.rrd else None,
            status=Status.FAILED,
            error="interrupted (Ctrl-C) before it finished; no output was written for it: "
            "run the batch again with --resume",
        )
        written = item.dst.is_file() and item.dst.stat().st_mtime >= began
        if written and (item.rrd is None or item.rrd.is_file()):
            try:
                check = check_infer_output(
                    item.dst, labels=labels, stride=stride, max_frames=max_frames
                )
            except RecordingError:
                pass
            else:
                row.status, row.error = Status.OK, None
                row.frames, row.objects_per_frame = check.frames, check.objects_per_frame
                row.note = "finished as the run was interrupted (Ctrl-C): the output is complete"
        rows[index] = row


def _write_manifest(path: Path, items: Sequence[BatchItem], rows: dict[int, ManifestRow]) -> Path:
    """Write one JSON line per recording, in input order, under a temporary name first."""
    from afford_logs.atomic import atomic_output

    with atomic_output(path, force=True) as tmp:
        tmp.write_text(
            "".join(json.dumps(rows[k].as_dict()) + "\n" for k in range(len(items)) if k in rows)
        )
    return path


def read_manifest(path: str | Path) -> list[dict[str, Any]]:
    """Return the rows of a ``manifest.jsonl``."""
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]


__all__ = [
    "MANIFEST_NAME",
    "BatchItem",
    "BatchSummary",
    "ManifestRow",
    "RaySession",
    "Status",
    "connect_ray",
    "find_recordings",
    "plan_items",
    "read_manifest",
    "run_batch",
]
