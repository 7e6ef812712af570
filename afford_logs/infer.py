"""``infer``: find the objects of each depth frame, predict their affordances, write MCAP.

Per depth frame: deproject -> localize (support plane, clusters, tracker ids) -> sample
(2048-point FPS, training normalisation) -> one batched forward pass for all objects of the
frame -> map the predictions back to every object point -> ``/afford/points`` and
``/afford/frame`` (see ``schemas/README.md``). The output MCAP holds every input message,
unchanged, in log-time order, with the two new channels next to the depth images they come
from (header stamp = the depth image's, log time = the depth message's).

Two readers of the same recording run side by side: one streams the depth frames, one every
message, so memory stays flat however long the recording is. The frames go through a
pipeline (:mod:`afford_logs.pipeline`): reading and decoding on a thread, the geometry
(deproject, localize, sample, the model's neighbourhoods) in worker processes
(:mod:`afford_logs.geometry.workers`; its C libraries hold the GIL, so on threads it took
turns with the model more than it overlapped), the tracker and the model on threads of their
own, a few frames apart, while the calling thread copies the messages and writes (on a
one-core machine, or with ``geometry_processes=0``, localize and sample run on threads
instead). ``pipelined=False`` does every step in turn on the calling thread. All write the
same output.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections import Counter, deque
from collections.abc import Callable, Generator, Iterator, Sequence
from dataclasses import dataclass, replace
from itertools import islice
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import NDArray

from afford_logs.errors import ConfigError, OutputError, RecordingError
from afford_logs.geometry.crops import FrameCropper, Located
from afford_logs.geometry.localize import LocalizeConfig
from afford_logs.labels import DEFAULT_QUERY, parse_labels
from afford_logs.summary import summarize_object
from afford_logs.types import STAGES, DepthFrame, FramePrediction, ObjectCrop, Prediction, UpSource

if TYPE_CHECKING:
    from afford_logs.geometry.workers import FrameGeometry, GeometryKey
    from afford_logs.model.runtime import PredictorBase as Predictor

HelpedFrame = tuple["FrameGeometry", list[Prediction]]
"""A frame cut and predicted without the tracker: its geometry (no crops) and the model's
answers on its crops (id 0), what :func:`help_frame` gives back."""

HELP_AHEAD = 8
"""Frames a helped run holds at most between reading them and writing them (those its helpers
have and those it predicted itself while waiting for them)."""


class FrameHelpers(Protocol):
    """Others that cut and predict frames of a run while it reads and writes (``batch``'s
    idle workers, at the end of a batch). ``send`` hands one a frame, or returns None when none
    has room (the run then predicts it itself); ``take`` waits for its answer, or returns None
    when the helper failed (the run then predicts the frame itself: a frame that cannot be
    predicted raises there, as it would have without help)."""

    def send(self, key: GeometryKey, frame: DepthFrame) -> Any | None: ...

    def ready(self, ticket: Any) -> bool: ...

    def take(self, ticket: Any) -> HelpedFrame | None: ...


def help_frame(
    key: GeometryKey, frame: DepthFrame, *, predictor: Predictor, labels: Sequence[str]
) -> HelpedFrame:
    """Cut ``frame`` with the cropper of ``key`` (untracked) and predict its crops: a helper's
    job for another run (:class:`FrameHelpers`), which tracks and writes it. The crops come back
    without their neighbourhoods (the model's, no longer needed), the geometry without its crops
    (the predictions carry them)."""
    from afford_logs.geometry.workers import cut_with_key

    geometry = cut_with_key(key, frame)
    return _predicted(geometry, predictor, tuple(labels))


def _predicted(
    geometry: FrameGeometry, predictor: Predictor, labels: tuple[str, ...]
) -> HelpedFrame:
    preds = predictor.predict_crops(geometry.crops, labels, timings=geometry.timings)
    slim = [replace(p, crop=replace(p.crop, structure=None)) for p in preds]
    return replace(geometry, crops=[]), slim


@dataclass
class InferSummary:
    """What a run did: frames, objects, per-stage medians, dominant label of each object id."""

    src: Path
    dst: Path
    rrd: Path | None
    labels: tuple[str, ...]
    frames: int
    objects_per_frame: list[int]
    median_ms: dict[str, float]
    dominant: dict[int, tuple[str, float, int]]  # id -> (label, mean share, frames seen)
    messages_in: int
    messages_out: int
    wall_s: float
    viewer: str | None = None  # the Rerun viewer streamed to (gRPC URL), if any
    runtime: str | None = None  # what ran the model: "numpy" or "torch"

    @property
    def fps(self) -> float:
        return self.frames / self.wall_s if self.wall_s > 0 else 0.0

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        return {
            "src": str(self.src),
            "dst": str(self.dst),
            "rrd": str(self.rrd) if self.rrd else None,
            "runtime": self.runtime,
            "labels": list(self.labels),
            "frames": self.frames,
            "objects_per_frame": self.objects_per_frame,
            "median_ms": self.median_ms,
            "dominant": {
                str(k): {"label": v[0], "share": v[1], "frames": v[2]}
                for k, v in sorted(self.dominant.items())
            },
            "messages_in": self.messages_in,
            "messages_out": self.messages_out,
            "wall_s": self.wall_s,
            "fps": self.fps,
            "viewer": self.viewer,
        }


def predict_frame(
    frame: DepthFrame, *, cropper: FrameCropper, predictor: Predictor, labels: Sequence[str]
) -> FramePrediction:
    """Crop the objects of one frame, predict them in one batched pass, summarise each.

    ``timings_ms`` of the result has the deproject, localize, sample and model stages.
    """
    steps = _FrameSteps(cropper=cropper, predictor=predictor, labels=tuple(labels))
    return steps.predict(steps.crop(frame))[1]


@dataclass
class _Cropped:
    """A frame between the geometry and the model: its crops and the stage timings so far."""

    frame: DepthFrame
    pixel_index: NDArray[np.int64]
    crops: list[ObjectCrop]
    timings: dict[str, float]
    up: tuple[NDArray[np.float64], UpSource]


@dataclass
class _FrameSteps:
    """The three per-frame steps of infer, as pipeline stages: localize, sample, the model.

    ``locate`` keeps the tracker's state from frame to frame, so frames must reach it in order
    (one pipeline stage is one thread: they do); ``sample`` and ``predict`` keep none.
    """

    cropper: FrameCropper
    predictor: Predictor
    labels: tuple[str, ...]

    def locate(self, frame: DepthFrame) -> tuple[DepthFrame, Located, dict[str, float]]:
        timings: dict[str, float] = {}
        return frame, self.cropper.locate(frame, timings), timings

    def sample(self, located: tuple[DepthFrame, Located, dict[str, float]]) -> _Cropped:
        frame, found, timings = located
        crops = self.cropper.sample(found, timings)
        return _Cropped(frame, found.pixel_index, crops, timings, (found.up, found.up_source))

    def crop(self, frame: DepthFrame) -> _Cropped:
        return self.sample(self.locate(frame))

    def predict(self, cropped: _Cropped) -> tuple[DepthFrame, FramePrediction]:
        preds = self.predictor.predict_crops(cropped.crops, self.labels, timings=cropped.timings)
        pred = _frame_prediction(
            cropped.frame, self.labels, preds, cropped.pixel_index, cropped.timings, up=cropped.up
        )
        return cropped.frame, pred

    def tracked(self, frame: DepthFrame, geometry: FrameGeometry) -> _Cropped:
        """A frame cut in a geometry worker, its objects given tracker ids here, in order."""
        up = (geometry.up, geometry.up_source)
        ids = self.cropper.assign_ids(geometry.centroids, up=up[0], up_source=up[1])
        crops = [replace(c, id=i) for c, i in zip(geometry.crops, ids, strict=True)]
        return _Cropped(frame, geometry.pixel_index, crops, geometry.timings, up)

    def key(self) -> GeometryKey:
        """What a geometry worker or a helper needs to cut frames as this run does."""
        cropper = self.cropper
        return (
            cropper.config,
            cropper.num_points,
            cropper.map_back,
            self.predictor.neighbourhood_levels(),
        )

    def untracked(self, frame: DepthFrame, key: GeometryKey) -> HelpedFrame:
        """What :func:`help_frame` gives, computed here (the tracker left alone)."""
        from afford_logs.geometry.workers import cut_frame

        geometry = cut_frame(self.cropper, frame, levels=key[3])
        return _predicted(geometry, self.predictor, self.labels)

    def finish(self, frame: DepthFrame, helped: HelpedFrame) -> tuple[DepthFrame, FramePrediction]:
        """A frame cut and predicted untracked, its objects given tracker ids here, in order."""
        geometry, preds = helped
        up = (geometry.up, geometry.up_source)
        ids = self.cropper.assign_ids(geometry.centroids, up=up[0], up_source=up[1])
        preds = [replace(p, crop=replace(p.crop, id=i)) for p, i in zip(preds, ids, strict=True)]
        pred = _frame_prediction(
            frame, self.labels, preds, geometry.pixel_index, geometry.timings, up=up
        )
        return frame, pred

    def helped(
        self, frames: Iterator[DepthFrame], helpers: FrameHelpers
    ) -> Generator[tuple[DepthFrame, FramePrediction], None, None]:
        """``(frame, prediction)`` of every frame, in order, each frame cut and predicted by a
        helper with room or else here while the helpers work, tracked here as it comes out."""
        key = self.key()
        # (frame, the helper's ticket, or the answer computed here)
        pending: deque[tuple[DepthFrame, Any, HelpedFrame | None]] = deque()

        def settle() -> tuple[DepthFrame, FramePrediction]:
            frame, ticket, answer = pending.popleft()
            if answer is None:
                answer = helpers.take(ticket)
            if answer is None:  # the helper failed: here (an error raises as it would have)
                answer = self.untracked(frame, key)
            return self.finish(frame, answer)

        for frame in frames:
            # without what the geometry does not read (as to the geometry's worker processes)
            ticket = helpers.send(key, replace(frame, color=None, ground_truth=None))
            pending.append(
                (frame, ticket, None if ticket is not None else self.untracked(frame, key))
            )
            while pending and (
                pending[0][2] is not None
                or helpers.ready(pending[0][1])
                or len(pending) > HELP_AHEAD
            ):
                yield settle()
        while pending:
            yield settle()

    def run(
        self,
        frames: Iterator[DepthFrame],
        *,
        pipelined: bool,
        processes: int = 0,
        helpers: FrameHelpers | None = None,
    ) -> contextlib.AbstractContextManager[Iterator[tuple[DepthFrame, FramePrediction]]]:
        """``(frame, prediction)`` of every frame, in order: pipelined, or in turn.

        Pipelined with ``processes`` > 0: the geometry in that many worker processes
        (:mod:`afford_logs.geometry.workers`), the model on a thread of this one; with 0,
        localize, sample and the model on threads of this process. In turn with ``helpers``:
        frames cut and predicted by them where they have room (:meth:`helped`).
        """
        if not pipelined:
            if helpers is not None:
                return contextlib.closing(self.helped(frames, helpers))
            return contextlib.nullcontext(self.predict(self.crop(f)) for f in frames)
        from afford_logs.pipeline import staged

        if processes <= 0:
            stages: list[Callable[[Any], Any]] = [self.locate, self.sample, self.predict]
            return contextlib.closing(staged(frames, stages, depth=2))
        from afford_logs.geometry.workers import geometry_pool

        cut = geometry_pool(processes).cut(
            frames,
            config=self.cropper.config,
            num_points=self.cropper.num_points,
            map_back=self.cropper.map_back,
            levels=self.predictor.neighbourhood_levels(),
        )
        tracked = _closing_map(self.tracked, cut)
        return contextlib.closing(staged(tracked, [self.predict], depth=2))


def _closing_map(
    fn: Callable[[DepthFrame, FrameGeometry], _Cropped],
    pairs: Iterator[tuple[DepthFrame, FrameGeometry]],
) -> Iterator[_Cropped]:
    """``fn(*pair)`` of each pair, closing ``pairs`` when this generator is closed (the
    pipeline's reader does so when it stops early: the worker's frames in flight are dropped)."""
    with contextlib.closing(pairs):  # type: ignore[type-var]
        for frame, geometry in pairs:
            yield fn(frame, geometry)


def _frame_prediction(
    frame: DepthFrame,
    labels: tuple[str, ...],
    preds: Sequence[Prediction],
    pixel_index: NDArray[np.int64],
    timings: dict[str, float],
    *,
    up: tuple[NDArray[np.float64], UpSource],
) -> FramePrediction:
    """Gather a frame's per-object predictions into one (points object after object)."""
    objects = tuple(
        summarize_object(
            object_id=p.crop.id,
            points=p.crop.points,
            scores=p.scores,
            label_ids=p.label_ids,
            labels=labels,
            sample_count=p.crop.sample_count,
            R_cam_object=p.crop.R_cam_object,
            up_source=p.crop.up_source,
        )
        for p in preds
    )

    def cat(parts: list[np.ndarray], empty: np.ndarray) -> np.ndarray:
        return np.concatenate(parts) if parts else empty

    scores = cat([p.scores for p in preds], np.zeros((0, len(labels)), np.float32))
    return FramePrediction(
        frame_index=frame.index,
        stamp_ns=frame.stamp_ns,
        log_time_ns=frame.log_time_ns,
        frame_id=frame.frame_id,
        labels=labels,
        objects=objects,
        points=cat([p.crop.points for p in preds], np.zeros((0, 3), np.float32)),
        object_ids=cat([np.full(len(p.crop.rows), p.crop.id) for p in preds], np.zeros(0, int)),
        # each crop's argmax, already taken (the same rows of scores)
        affordance_ids=cat([p.label_ids for p in preds], np.zeros(0, np.int64)),
        scores=scores,
        pixel_index=cat([pixel_index[p.crop.rows] for p in preds], np.zeros(0, np.int64)),
        timings_ms={k: timings[k] for k in STAGES if k in timings},
        up=up[0],
        up_source=up[1],
    )


class _Run:
    """One infer run: write each predicted frame's two messages, log it, count."""

    def __init__(
        self,
        labels: tuple[str, ...],
        *,
        writer: Any,
        logger: Any,
        on_frame: Callable[[FramePrediction], None] | None,
        bar: Any,
    ) -> None:
        self.labels = labels
        self.writer = writer
        self.logger = logger
        self.on_frame = on_frame
        self.bar = bar
        # only counts: a long recording must not pile up frames
        self.objects_per_frame: list[int] = []
        self.stage_ms: dict[str, list[float]] = {s: [] for s in STAGES}
        self.dominant: dict[int, list[tuple[str, float]]] = {}
        self.messages_in = self.messages_out = 0

    def replay(
        self, messages: Iterator[Any], frames: Iterator[tuple[DepthFrame, FramePrediction]]
    ) -> None:
        """Copy every input message, each frame's predictions after the messages before it."""
        from afford_logs.io.afford_msgs import FRAME_TOPIC, POINTS_TOPIC

        pending = next(frames, None)
        for msg in messages:
            if msg.topic in (POINTS_TOPIC, FRAME_TOPIC):
                continue  # an earlier infer's output: replaced by this run's
            # Frames go out after every message up to their own log time.
            while pending is not None and pending[1].log_time_ns < msg.log_time_ns:
                self.process(*pending)
                pending = next(frames, None)
            self.writer.write_message(msg)
            self.messages_in += 1
            self.messages_out += 1
        while pending is not None:
            self.process(*pending)
            pending = next(frames, None)

    def process(self, frame: DepthFrame, pred: FramePrediction) -> None:
        """Write one frame's /afford/points and /afford/frame, log and count it."""
        from afford_logs.io import afford_msgs as msgs

        t0 = time.perf_counter()
        for topic, msgtype, cdr in (
            (msgs.POINTS_TOPIC, msgs.POINTS_MSGTYPE, msgs.encode_points(pred)),
            (msgs.FRAME_TOPIC, msgs.FRAME_MSGTYPE, msgs.encode_frame(pred)),
        ):
            self.writer.write(topic=topic, msgtype=msgtype, cdr=cdr, log_time_ns=pred.log_time_ns)
        self.messages_out += 2
        # writing is timed after /afford/frame is encoded: the summary and Rerun have it
        pred = replace(
            pred, timings_ms={**pred.timings_ms, "write": (time.perf_counter() - t0) * 1e3}
        )
        if self.logger is not None:
            self.logger.start_frame(index=frame.index, log_time_ns=frame.log_time_ns)
            self.logger.log_depth_frame(frame)
            self.logger.log_prediction(pred)
        for s in STAGES:
            self.stage_ms[s].append(pred.timings_ms.get(s, 0.0))
        for o in pred.objects:
            self.dominant.setdefault(o.id, []).append((o.dominant_label, o.dominant_fraction))
        self.objects_per_frame.append(len(pred.objects))
        if self.on_frame is not None:
            self.on_frame(pred)
        self.bar.update(1)

    def summary(
        self, *, src: Path, dst: Path, rrd: Path | None, viewer: str | None, wall_s: float
    ) -> InferSummary:
        """What the run did (see :class:`InferSummary`)."""
        dominant = {}
        for oid, items in self.dominant.items():
            best = Counter(n for n, _ in items).most_common(1)[0][0]  # ties: the first seen
            share = float(np.mean([s for n, s in items if n == best]))
            dominant[oid] = (best, share, len(items))
        return InferSummary(
            src=src,
            dst=dst,
            rrd=rrd,
            labels=self.labels,
            frames=len(self.objects_per_frame),
            objects_per_frame=self.objects_per_frame,
            median_ms={s: float(np.median(v)) if v else 0.0 for s, v in self.stage_ms.items()},
            dominant=dominant,
            messages_in=self.messages_in,
            messages_out=self.messages_out,
            wall_s=wall_s,
            viewer=viewer,
        )


def _progress(enabled: bool, total: int | None) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, unit="frame", desc="infer", disable=not enabled, leave=False)


def _frame_total(rec: Any, stride: int, max_frames: int | None) -> int | None:
    """Number of frames the run will process, from the recording's message counts."""
    primary = rec.depth_topics[0] if rec.depth_topics else None
    count = next((t.count for t in rec.topics if t.topic == primary), None)
    if count is None:
        return max_frames
    total = -(-int(count) // stride)
    return min(total, max_frames) if max_frames is not None else total


def _check_arguments(
    *, dst: Path, rrd: str | Path | None, stride: int, max_frames: int | None
) -> None:
    if stride < 1:
        raise RecordingError(f"--stride must be >= 1, got {stride}")
    if max_frames is not None and max_frames < 1:
        raise RecordingError(f"--max-frames must be >= 1, got {max_frames}")
    if dst.suffix.lower() != ".mcap":
        raise OutputError(f"output {dst} must end in .mcap")
    if rrd is not None and Path(rrd).resolve() == dst.resolve():
        raise OutputError(f"--rrd {rrd} is the same file as the MCAP output")


def infer_recording(
    *,
    src: str | Path,
    dst: str | Path,
    labels: str | Sequence[str] | None = None,
    model: str | Path | None = None,
    device: str = "cpu",
    stride: int = 1,
    max_frames: int | None = None,
    rrd: str | Path | None = None,
    connect: str | None = None,
    spawn: bool = False,
    force: bool = False,
    progress: bool = True,
    localize: LocalizeConfig | None = None,
    on_frame: Callable[[FramePrediction], None] | None = None,
    predictor: Any | None = None,
    runtime: str = "auto",
    pipelined: bool = True,
    compression: str = "lz4",
    geometry_processes: int | None = None,
    helpers: FrameHelpers | None = None,
) -> InferSummary:
    """Run localization and the affordance model over a recording and write the output MCAP.

    ``labels`` free text ("grasp, pour") or a list; ``none`` is appended; None queries the
    18 OpenAD affordances (:data:`afford_logs.labels.DEFAULT_QUERY`). ``model`` None
    takes the shipped checkpoint. ``stride`` keeps every n-th depth frame, ``max_frames`` stops
    after that many processed frames (every input message is still carried over). ``rrd`` also
    writes a Rerun recording; ``connect`` (a viewer's address, "" for Rerun's default) or
    ``spawn`` (a new native viewer) streams the frames live as they are computed.
    ``on_frame`` gets each frame's :class:`FramePrediction`. ``predictor``: one already
    loaded by ``load_inference_predictor`` (then ``model``, ``device`` and ``runtime`` are
    not used), so that ``batch`` workers load the model once for many recordings.
    ``runtime``: what runs the model (auto: the numpy student where it runs the checkpoint,
    else torch; see :func:`afford_logs.model.runtime.load_inference_predictor`). ``pipelined``: reading, the
    geometry and the model overlap, on threads and the geometry's worker processes (the
    default; same output as False, which runs them in turn, for debugging). ``geometry_processes``: worker processes the pipeline cuts
    the frames in (None: two where the machine has a second core; 0: on threads of this
    process; the output is the same). ``compression``: of the output MCAP's chunks (lz4,
    zstd, none; the messages are the same). ``helpers``: others that cut and predict frames
    of an in-turn run (``pipelined=False``; :class:`FrameHelpers`, as ``batch``'s idle workers
    do at the end of a batch; the output is the same). Raises LabelError,
    CheckpointError, RecordingError / LayoutError, OutputError (output exists without
    ``force``, or is the input).
    """
    from afford_logs.atomic import atomic_output
    from afford_logs.heap import keep_freed_memory
    from afford_logs.io import afford_msgs as msgs
    from afford_logs.io.bags import open_recording
    from afford_logs.io.mcap_out import (
        METADATA_NAME,
        POINTCLOUD2_MSGDEF,
        McapRos2Writer,
        compression_of,
    )

    keep_freed_memory()  # the per-frame clouds, masks and crops: their pages kept

    src, dst = Path(src), Path(dst)
    if labels is None:
        labels = DEFAULT_QUERY
    query = tuple(parse_labels(labels if isinstance(labels, str) else list(labels)))
    _check_arguments(dst=dst, rrd=rrd, stride=stride, max_frames=max_frames)
    chunks = compression_of(compression)  # a ConfigError before anything loads
    _check_live(connect=connect, spawn=spawn)  # before the model loads: fail fast
    started = time.perf_counter()
    processes = _geometry_processes(pipelined, geometry_processes)
    if processes:
        from afford_logs.geometry.workers import geometry_pool

        geometry_pool(processes)  # the workers start now, while the model loads
    if predictor is None:
        from afford_logs.model.runtime import load_inference_predictor  # after the workers start

        predictor = load_inference_predictor(model, device=device, runtime=runtime)
    cropper = FrameCropper(localize=localize, num_points=predictor.num_points)
    steps = _FrameSteps(cropper=cropper, predictor=predictor, labels=query)
    predictor.embed(query)  # the labels' text, encoded once per run before the frames
    with (
        open_recording(src) as rec_frames,
        open_recording(src, layout=rec_frames.layout) as rec_msgs,
        atomic_output(dst, force=force, inputs=[src]) as tmp,
        _open_rrd(rrd, query, force=force, src=src, connect=connect, spawn=spawn) as logger,
    ):
        with tmp.open("wb") as stream, McapRos2Writer(stream, compression=chunks) as writer:
            writer.write_metadata(METADATA_NAME, rec_frames.afford_metadata())
            writer.add_schema_text(msgs.FRAME_MSGTYPE, msgs.frame_msgdef())
            writer.add_schema_text(msgs.POINTS_MSGTYPE, POINTCLOUD2_MSGDEF)
            with _progress(progress, _frame_total(rec_frames, stride, max_frames)) as bar:
                run = _Run(query, writer=writer, logger=logger, on_frame=on_frame, bar=bar)
                frames = islice(rec_frames.depth_frames(stride=stride), max_frames)
                with (
                    _model_threads(pipelined),
                    steps.run(
                        frames, pipelined=pipelined, processes=processes, helpers=helpers
                    ) as predicted,
                ):
                    run.replay(rec_msgs.messages(), predicted)
        if not run.objects_per_frame:
            raise RecordingError(
                f"{src} has no depth frames to run on (depth topic "
                f"{rec_frames.depth_topics[0] if rec_frames.depth_topics else '?'})"
            )
    if logger is not None and logger.stream_error:  # the MCAP and .rrd are in place
        raise OutputError(f"wrote {dst}, but {logger.stream_error}")
    rrd_path = Path(rrd) if rrd is not None else None
    return replace(
        run.summary(
            src=src,
            dst=dst,
            rrd=rrd_path,
            viewer=logger.url if logger is not None else None,
            wall_s=time.perf_counter() - started,
        ),
        runtime=getattr(predictor, "runtime", None),
    )


def warm_imports() -> None:
    """Import what :func:`infer_recording` imports when it runs (readers, writers, message
    types), for a process to do it before its first recording."""
    from afford_logs import atomic, heap  # noqa: F401
    from afford_logs.io import afford_msgs, bags, mcap_out  # noqa: F401
    from afford_logs.io.ros import ros1_store, shared_ros2_store

    ros1_store(), shared_ros2_store()  # their modules: a few hundred message classes each


def _geometry_processes(pipelined: bool, asked: int | None) -> int:
    if not pipelined:
        return 0
    if asked is None:
        from afford_logs.geometry.workers import default_processes

        return default_processes()
    if asked < 0:
        raise ConfigError(f"geometry_processes must be >= 0, got {asked}")
    return asked


@contextlib.contextmanager
def _model_threads(pipelined: bool) -> Iterator[None]:
    """One BLAS thread for the geometry's small products, and one torch thread for the model
    while the pipeline runs the geometry next to it (pykdtree keeps each thread to one of its
    own: :mod:`afford_logs.geometry.kdtree`).

    On a machine of a few cores, torch's default (a thread per core) spins against the
    geometry thread for the same cores and the forward pass gets several times slower; so do
    OpenBLAS's threads, woken for every (N, 3) @ (3,) product of the localizer.
    """
    from afford_logs.model.threads import one_blas_thread

    with one_blas_thread():
        if not pipelined or "torch" not in sys.modules:  # the numpy model: one BLAS thread
            yield
            return
        from afford_logs.model.threads import limit_threads, torch_threads

        before = torch_threads()
        limit_threads(1)
        try:
            yield
        finally:
            limit_threads(before)


def _check_live(*, connect: str | None, spawn: bool) -> None:
    if connect is not None or spawn:
        from afford_logs.viz.live import check_live

        check_live(connect=connect, spawn=spawn)


def _open_rrd(
    rrd: str | Path | None,
    labels: Sequence[str],
    *,
    force: bool,
    src: Path,
    connect: str | None = None,
    spawn: bool = False,
) -> contextlib.AbstractContextManager[Any]:
    """The RerunLogger writing ``rrd`` and/or streaming live (closed on success, aborted on
    error), or a no-op context when there is neither."""
    if rrd is None and connect is None and not spawn:
        return contextlib.nullcontext()
    from afford_logs.viz.logger import RerunLogger

    if rrd is not None and Path(rrd).resolve() == src.resolve():
        raise OutputError(f"--rrd {rrd} is the input recording; choose another path")
    return RerunLogger(
        labels, rrd, force=force, recording_name=src.stem, connect=connect, spawn=spawn
    )
