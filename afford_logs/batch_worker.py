"""What runs on each Ray worker of ``batch``: the InferWorker actor and the rows it returns.

Kept apart from :mod:`afford_logs.batch` (the driver) so that a worker process imports only
what it runs. A worker holds ``threads`` CPUs and keeps torch, OpenMP and BLAS to that many
threads (pykdtree's queries to one: :mod:`afford_logs.geometry.kdtree`): N workers on N cores
with N threads each would oversubscribe the machine and together run slower than one alone.
The limits are set in the actor's own environment when it starts, before it imports torch (and
by threadpoolctl for the libraries the worker process has loaded already), not through a Ray
``runtime_env``: an actor with a runtime environment gets a freshly
spawned worker process instead of one of the idle ones Ray keeps ready, about a second more
per worker (measured on 2 cores: 2.8-3.0 s against 1.8-2.2 s from creating the actor to torch
loaded in it). The model runs in numpy where it can (:mod:`afford_logs.model.runtime`): such a
worker does not import torch at all, unless a label has to be encoded.
"""

from __future__ import annotations

import enum
import os
import socket
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from afford_logs.errors import RecordingError

FRAME_REPORT_S = 0.5  # how often a worker tells the driver how many frames it has done
HELPER_FRAMES = 2  # frames a helping worker holds at once for the run it helps
HELPER_TIMEOUT_S = 10.0  # a helper that has not answered by then is dropped (frame done here)
CONTROL = "control"
"""The actor's concurrency group of calls that must not wait for a running recording
(``add_helper``); every other call runs one at a time in the default group."""


class Status(enum.StrEnum):
    """Outcome of one recording in a batch run."""

    OK = "ok"
    FAILED = "failed"
    SKIPPED = "skipped"


@dataclass(frozen=True)
class BatchItem:
    """One recording to run and where its outputs go (absolute paths)."""

    src: Path
    dst: Path
    rrd: Path | None = None


@dataclass
class ManifestRow:
    """One line of ``manifest.jsonl``."""

    source: str
    output: str
    status: Status
    error: str | None = None
    frames: int = 0
    objects_per_frame: list[int] = field(default_factory=list)
    seconds: float = 0.0
    rrd: str | None = None
    note: str | None = None  # why a recording was skipped, or ran again under --resume
    worker: str | None = None  # host:pid of the worker that ran it
    started: float | None = None  # when the worker began it (Unix time, s)
    helped_frames: int = 0  # frames other (idle) workers cut and predicted for it
    # actor ids of the helpers that failed this run (for the driver; not in the manifest)
    failed_helpers: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)
        del out["failed_helpers"]
        out["status"] = self.status.value
        out["seconds"] = round(self.seconds, 3)
        if self.started is not None:
            out["started"] = round(self.started, 3)
        return out


def worker_env(threads: int) -> dict[str, str]:
    """Worker environment: OpenMP (torch, pykdtree), BLAS, tokenizers at ``threads``; no hub."""
    n = str(max(1, threads))
    return {
        "OMP_NUM_THREADS": n,
        "MKL_NUM_THREADS": n,
        "OPENBLAS_NUM_THREADS": n,
        "TOKENIZERS_PARALLELISM": "false",
        "HF_HUB_OFFLINE": "1",
        "TRANSFORMERS_OFFLINE": "1",
    }


class FrameCounter:
    """A Ray actor (no CPU) that sums the frames workers report, for the driver's progress bar."""

    def __init__(self) -> None:
        self.frames = 0

    def add(self, frames: int) -> None:
        self.frames += frames

    def total(self) -> int:
        return self.frames


class InferWorker:
    """A Ray actor: the model loaded once, then ``infer_recording`` per recording."""

    def __init__(
        self,
        *,
        labels: Sequence[str],
        model: str | None,
        device: str,
        stride: int,
        runtime: str = "auto",
        embeddings: dict[str, Any] | None = None,
        max_frames: int | None,
        threads: int,
        counter: Any | None = None,
        warm: bool = False,
    ) -> None:
        # Read by OpenMP, BLAS and torch when they load, which in this process is after this
        # for torch; numpy (and its BLAS) Ray's worker process may have loaded already, with
        # the driver's environment (OMP_NUM_THREADS=1 there gave a 2-CPU worker 1 BLAS
        # thread): those libraries are set now, by threadpoolctl, and stay so.
        os.environ.update(worker_env(threads))
        from threadpoolctl import threadpool_limits

        self._limits = threadpool_limits(limits=max(1, threads))
        self.labels = tuple(labels)
        self.model = model
        self.device = device
        self.runtime = runtime
        self.embeddings = embeddings  # of labels the checkpoint does not cache, from the driver
        self.stride = stride
        self.max_frames = max_frames
        self.threads = threads
        self.counter = counter
        self.name = f"{socket.gethostname()}:{os.getpid()}"
        self._predictor: Any = None
        self.helpers: list[Any] = []  # idle workers lent to the running recording
        if warm:
            self.warm_up()

    def warm_up(self) -> None:
        """Import what a recording needs and load the model, before the first one comes.

        The first recording pays for it otherwise (a few tenths of a second): the same, for a
        worker that runs recordings, but a worker lent as a helper from the start (fewer
        recordings than workers) answers its first frames that much sooner. Not for ``--resume``,
        which may skip every recording and then never needs the model.
        """
        from afford_logs.geometry.workers import prepare_geometry
        from afford_logs.infer import warm_imports

        try:
            warm_imports()
            prepare_geometry()
            self._load()
        except Exception:  # e.g. a checkpoint this node cannot read: the first recording
            pass  # loads it again and its row says why, where here the actor would just die

    def add_helper(self, helper: Any) -> None:
        """Lend ``helper`` (another InferWorker) to the recording running now: it cuts and
        predicts some of its frames (call in the ``CONTROL`` group, beside ``run``)."""
        self.helpers.append(helper)

    def help_frame(self, key: Any, frame: Any) -> Any:
        """Cut and predict one frame of another worker's recording
        (:func:`afford_logs.infer.help_frame`)."""
        from afford_logs.infer import help_frame

        return help_frame(key, frame, predictor=self._load(), labels=self.labels)

    def describe(self) -> dict[str, Any]:
        """Return where this worker runs, what runs its model, and how many threads BLAS and
        torch (None where the worker has not imported it) start with in it."""
        import numpy  # noqa: F401  (loads its BLAS, for threadpoolctl to see)
        from threadpoolctl import threadpool_info

        torch_loaded = "torch" in sys.modules
        if torch_loaded:
            from afford_logs.model.threads import torch_threads
        return {
            "worker": self.name,
            "runtime": getattr(self._predictor, "runtime", None),
            "torch_threads": torch_threads() if torch_loaded else None,
            "blas_threads": sorted(
                {p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"}
            ),
            "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
            "warm": self._predictor is not None and "afford_logs.io.bags" in sys.modules,
        }

    def _load(self) -> Any:
        # Loaded on first use: a --resume run that skips everything never pays for it.
        if self._predictor is None:
            from afford_logs.model.runtime import load_inference_predictor

            predictor = load_inference_predictor(
                self.model, device=self.device, runtime=self.runtime
            )
            if self.embeddings:
                predictor.add_embeddings(self.embeddings)
            self._predictor = predictor
        if "torch" in sys.modules:  # the torch model, or the text encoder of a label
            from afford_logs.model.threads import limit_threads

            limit_threads(self.threads)
        return self._predictor

    def run(self, item: BatchItem, *, resume: bool, force: bool) -> ManifestRow:
        """Run one recording; every error becomes a failed row, so the batch goes on."""
        from afford_logs.errors import AffordLogsError
        from afford_logs.infer import infer_recording

        t0 = time.perf_counter()
        row = ManifestRow(
            source=str(item.src),
            output=str(item.dst),
            rrd=str(item.rrd) if item.rrd else None,
            status=Status.FAILED,
            worker=self.name,
            started=time.time(),
        )
        overwrite = force
        if resume and item.dst.exists():
            done, note = self._complete(item)
            if done is not None:
                row.status, row.note = Status.SKIPPED, note
                row.frames, row.objects_per_frame = done.frames, done.objects_per_frame
                row.seconds = time.perf_counter() - t0
                return row
            row.note, overwrite = note, True
        report = _FrameReporter(self.counter)
        # one thread: helped in turn; more: infer's own pipeline, which takes no helpers
        helpers = RayHelpers(self.helpers) if self.threads == 1 else None
        try:
            summary = infer_recording(
                src=item.src,
                dst=item.dst,
                labels=self.labels,
                predictor=self._load(),
                stride=self.stride,
                max_frames=self.max_frames,
                rrd=item.rrd,
                force=overwrite,
                progress=False,
                on_frame=report,
                # infer's pipeline threads would use more than the CPUs Ray granted this
                # actor: workers side by side would then share cores they were not given
                pipelined=self.threads > 1,
                helpers=helpers,
            )
            row.status = Status.OK
            row.frames, row.objects_per_frame = summary.frames, summary.objects_per_frame
        except AffordLogsError as err:
            row.error = str(err)
        except Exception as err:  # a bug on one recording must not end the whole batch
            row.error = f"unexpected {type(err).__name__} while running infer: {err}"
        finally:
            report.flush(wait=True)  # counted before the row reaches the driver
            self.helpers = []  # theirs again: the driver lends them anew
        if helpers is not None:
            row.helped_frames = helpers.helped
            row.failed_helpers = sorted(helpers.failed_keys)
            if helpers.errors:
                why = f"a helper failed ({helpers.errors[0]}): its frames were done here"
                row.note = f"{row.note}; {why}" if row.note else why
        row.seconds = time.perf_counter() - t0
        return row

    def _complete(self, item: BatchItem) -> tuple[Any, str]:
        """(check, note) when the existing output is complete, else (None, why it is not)."""
        from afford_logs.io.infer_output import check_infer_output

        try:
            check = check_infer_output(
                item.dst, labels=self.labels, stride=self.stride, max_frames=self.max_frames
            )
        except RecordingError as err:
            return None, f"existing output not kept ({err}); ran it again"
        if item.rrd is not None and not item.rrd.is_file():
            return None, f"existing output has no {item.rrd.name} beside it; ran it again"
        return check, (
            f"output exists and is complete: readable MCAP with a summary, {check.frames} frames "
            f"on /afford/frame and /afford/points for {check.depth_messages} depth images, "
            "the same labels"
        )


def actor_key(actor: Any) -> str:
    """An actor's id: the same for every handle of it (in the driver and in the workers)."""
    return str(actor._actor_id.hex())


class RayHelpers:
    """:class:`afford_logs.infer.FrameHelpers` over InferWorker actors lent to a run.

    ``lent`` is the worker's list, which the driver adds to while the run goes on (through
    ``add_helper``); each helper holds at most ``HELPER_FRAMES`` frames whose answers are not
    in yet. A helper whose call fails (its process died) or does not answer within
    ``timeout_s`` (its node stalled) gets no more frames, and the run predicts its frames
    itself: the frames it still holds are taken only if their answers are in already. The
    driver hears of it (``failed_keys``) and lends it no more.
    """

    def __init__(self, lent: list[Any], *, timeout_s: float = HELPER_TIMEOUT_S) -> None:
        self.lent = lent
        self.timeout_s = timeout_s
        self.held: dict[int, int] = {}  # id(helper) -> its frames whose answers are not in
        self.owner: dict[Any, Any] = {}  # ticket -> helper
        self.waiting: set[Any] = set()  # tickets whose answers are not in
        self.failed: set[int] = set()
        self.failed_keys: set[str] = set()  # actor ids, for the driver
        self.errors: list[str] = []
        self.helped = 0

    def send(self, key: Any, frame: Any) -> Any | None:
        self._collect()
        free = [
            h
            for h in list(self.lent)  # the driver may append to it meanwhile
            if id(h) not in self.failed and self.held.get(id(h), 0) < HELPER_FRAMES
        ]
        if not free:
            return None
        helper = min(free, key=lambda h: self.held.get(id(h), 0))
        ticket = helper.help_frame.remote(key, frame)
        self.held[id(helper)] = self.held.get(id(helper), 0) + 1
        self.owner[ticket] = helper
        self.waiting.add(ticket)
        return ticket

    def _collect(self) -> None:
        """Free the room of each helper whose answers have come in (taken or not yet): one
        that is done waits on no slower helper's frame ahead of its own."""
        if self.waiting:
            import ray

            done, _ = ray.wait(list(self.waiting), num_returns=len(self.waiting), timeout=0)
            for ticket in done:
                self._answered(ticket)

    def _answered(self, ticket: Any) -> None:
        if ticket in self.waiting:
            self.waiting.discard(ticket)
            self.held[id(self.owner[ticket])] -= 1

    def ready(self, ticket: Any) -> bool:
        import ray

        done, _ = ray.wait([ticket], timeout=0)
        return bool(done)

    def take(self, ticket: Any) -> Any | None:
        import ray

        helper = self.owner[ticket]
        # from one that failed already, only an answer that is in (no second wait)
        timeout = 0 if id(helper) in self.failed else self.timeout_s
        try:
            answer = ray.get(ticket, timeout=timeout)
        except ray.exceptions.RayError as err:  # died, stalled, or the frame raised there
            self._answered(ticket)
            del self.owner[ticket]
            if id(helper) not in self.failed:
                self.failed.add(id(helper))
                self.failed_keys.add(actor_key(helper))
                self.errors.append(" ".join(str(err).split())[:200] or type(err).__name__)
            return None
        self._answered(ticket)
        del self.owner[ticket]
        self.helped += 1
        return answer


class _FrameReporter:
    """``on_frame`` callback: counts frames, tells the counter actor every FRAME_REPORT_S."""

    def __init__(self, counter: Any | None, *, interval_s: float = FRAME_REPORT_S) -> None:
        self.counter = counter
        self.interval_s = interval_s
        self.pending = 0
        self.last = time.monotonic()
        self.sent: Any | None = None  # the last report sent: one caller's calls run in order

    def __call__(self, _result: Any) -> None:
        self.pending += 1
        if time.monotonic() - self.last >= self.interval_s:
            self.flush()

    def flush(self, *, wait: bool = False) -> None:
        """Send the frames counted since the last report; ``wait``: until the counter has every
        report sent, those sent before without waiting included (a fresh counter actor may not
        have run them yet: waiting only for a last one with nothing pending left the bar short
        of the frames of a recording that had just finished)."""
        if self.counter is not None and self.pending:
            self.sent = self.counter.add.remote(self.pending)  # otherwise fire and forget
        if wait and self.sent is not None:
            import ray

            try:
                ray.get(self.sent, timeout=10)
            except Exception:  # progress only: never fail a recording on it
                pass
            self.sent = None
        self.pending, self.last = 0, time.monotonic()
