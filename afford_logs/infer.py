"""``infer``: find the objects of each depth frame, predict their affordances, write MCAP.

Per depth frame: deproject -> localize (support plane, clusters, tracker ids) -> sample
(2048-point FPS, training normalisation) -> one batched forward pass for all objects of the
frame -> map the predictions back to every object point -> ``/afford/points`` and
``/afford/frame`` (see ``schemas/README.md``). The output MCAP holds every input message,
unchanged, in log-time order, with the two new channels next to the depth images they come
from (header stamp = the depth image's, log time = the depth message's).

Two readers of the same recording run side by side: one streams the depth frames, one every
message, so memory stays flat however long the recording is.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from itertools import islice
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.errors import OutputError, RecordingError
from afford_logs.geometry.crops import FrameCropper
from afford_logs.geometry.localize import LocalizeConfig
from afford_logs.geometry.sample import NUM_POINTS
from afford_logs.labels import parse_labels
from afford_logs.types import DepthFrame

STAGES: tuple[str, ...] = ("deproject", "localize", "sample", "model", "write")


@dataclass
class FrameResult:
    """Everything infer computed for one depth frame (arrays over the object points)."""

    frame: DepthFrame
    labels: tuple[str, ...]
    points_cam: NDArray[np.float32]  # (N, 3) all valid points of the frame
    object_points: NDArray[np.float32]  # (M, 3) points of all objects, object after object
    object_ids: NDArray[np.uint16]  # (M,)
    affordance_ids: NDArray[np.uint8]  # (M,) index into labels
    scores: NDArray[np.float32]  # (M, L)
    pixel_index: NDArray[np.int64]  # (M,) flat index into the depth image
    objects: list[Any] = field(default_factory=list)  # afford_msgs.ObjectSummary per object
    timings_ms: dict[str, float] = field(default_factory=dict)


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

    @property
    def fps(self) -> float:
        return self.frames / self.wall_s if self.wall_s > 0 else 0.0

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        return {
            "src": str(self.src),
            "dst": str(self.dst),
            "rrd": str(self.rrd) if self.rrd else None,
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


class FramePipeline:
    """The per-frame work of infer: crop the objects, one batched forward pass, map back."""

    def __init__(
        self,
        *,
        predictor: Any,
        labels: Sequence[str],
        localize: LocalizeConfig | None = None,
        num_points: int = NUM_POINTS,
    ) -> None:
        self.predictor = predictor
        self.labels = tuple(labels)
        self.cropper = FrameCropper(localize=localize, num_points=num_points)

    def run(self, frame: DepthFrame) -> FrameResult:
        """Process one frame: crops, one batched forward pass, predictions on every point."""
        from afford_logs.io.afford_msgs import ObjectSummary, summarize_labels

        timings: dict[str, float] = {}
        points, pixel_index, crops = self.cropper.crops(frame, timings)
        n_labels = len(self.labels)
        preds = self.predictor.predict_crops(crops, self.labels, timings=timings)
        objects = []
        for pred in preds:
            crop, pts = pred.crop, pred.crop.points
            fraction, max_score, dominant, share = summarize_labels(
                self.labels, pred.label_ids, pred.scores
            )
            objects.append(
                ObjectSummary(
                    id=crop.id,
                    centroid=pts.mean(axis=0),
                    box_min=pts.min(axis=0),
                    box_max=pts.max(axis=0),
                    point_count=len(crop.rows),
                    sample_count=crop.sample_count,
                    label_fraction=fraction,
                    label_max_score=max_score,
                    dominant_label=dominant,
                    dominant_fraction=share,
                )
            )
        scores_all = (
            np.concatenate([p.scores for p in preds])
            if preds
            else np.zeros((0, n_labels), np.float32)
        )
        return FrameResult(
            frame=frame,
            labels=self.labels,
            points_cam=points,
            object_points=np.concatenate([c.points for c in crops])
            if crops
            else np.zeros((0, 3), np.float32),
            object_ids=np.concatenate([np.full(len(c.rows), c.id, np.uint16) for c in crops])
            if crops
            else np.zeros(0, np.uint16),
            affordance_ids=scores_all.argmax(axis=1).astype(np.uint8),
            scores=scores_all,
            pixel_index=np.concatenate([pixel_index[c.rows] for c in crops])
            if crops
            else np.zeros(0, np.int64),
            objects=objects,
            timings_ms=timings,
        )


def _encode(result: FrameResult, label_fields: Sequence[str]) -> tuple[bytes, bytes]:
    from afford_logs.io.afford_msgs import FrameSummary, encode_frame, encode_points, timings_dict

    f = result.frame
    points_cdr = encode_points(
        points=result.object_points,
        object_id=result.object_ids,
        affordance_id=result.affordance_ids,
        scores=result.scores,
        label_fields=label_fields,
        pixel_index=result.pixel_index,
        frame_id=f.frame_id,
        stamp_ns=f.stamp_ns,
    )
    frame_cdr = encode_frame(
        FrameSummary(
            stamp_ns=f.stamp_ns,
            frame_id=f.frame_id,
            frame_index=f.index,
            labels=result.labels,
            label_fields=tuple(label_fields),
            objects=tuple(result.objects),
            timings_ms=timings_dict(result.timings_ms),
        )
    )
    return points_cdr, frame_cdr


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


def infer_recording(
    *,
    src: str | Path,
    dst: str | Path,
    labels: str | Sequence[str],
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
    on_frame: Callable[[FrameResult], None] | None = None,
) -> InferSummary:
    """Run localization and the affordance model over a recording and write the output MCAP.

    ``labels`` free text ("grasp, pour") or a list; ``none`` is appended. ``model`` None
    takes the shipped checkpoint. ``stride`` keeps every n-th depth frame, ``max_frames`` stops
    after that many processed frames (every input message is still carried over). ``rrd`` also
    writes a Rerun recording; ``connect`` (a viewer's address, "" for Rerun's default) or
    ``spawn`` (a new native viewer) streams the frames live as they are computed. Raises LabelError, CheckpointError, RecordingError / LayoutError,
    OutputError (output exists without ``force``, or is the input).
    """
    from afford_logs.atomic import atomic_output
    from afford_logs.io.afford_msgs import (
        FRAME_MSGTYPE,
        FRAME_TOPIC,
        POINTS_MSGTYPE,
        POINTS_TOPIC,
        frame_msgdef,
        label_field_names,
    )
    from afford_logs.io.bags import open_recording
    from afford_logs.io.mcap_out import METADATA_NAME, POINTCLOUD2_MSGDEF, McapRos2Writer
    from afford_logs.model.predictor import load_predictor

    src, dst = Path(src), Path(dst)
    query = tuple(parse_labels(labels if isinstance(labels, str) else list(labels)))
    if stride < 1:
        raise RecordingError(f"--stride must be >= 1, got {stride}")
    if max_frames is not None and max_frames < 1:
        raise RecordingError(f"--max-frames must be >= 1, got {max_frames}")
    if dst.suffix.lower() != ".mcap":
        raise OutputError(f"output {dst} must end in .mcap")
    if rrd is not None and Path(rrd).resolve() == dst.resolve():
        raise OutputError(f"--rrd {rrd} is the same file as the MCAP output")
    label_fields = label_field_names(query)
    _check_live(connect=connect, spawn=spawn)  # before the model loads: fail fast
    started = time.perf_counter()
    predictor = load_predictor(model, device=device)
    pipeline = FramePipeline(
        predictor=predictor, labels=query, localize=localize, num_points=predictor.num_points
    )

    objects_per_frame: list[int] = []  # only counts: a long recording must not pile up frames
    stage_ms: dict[str, list[float]] = {s: [] for s in STAGES}
    dominant: dict[int, list[tuple[str, float]]] = {}
    messages_in = messages_out = 0
    with (
        open_recording(src) as rec_frames,
        open_recording(src, layout=rec_frames.layout) as rec_msgs,
        atomic_output(dst, force=force, inputs=[src]) as tmp,
    ):
        logger = _open_rrd(rrd, query, force=force, src=src, connect=connect, spawn=spawn)
        try:
            with tmp.open("wb") as stream, McapRos2Writer(stream) as writer:
                writer.write_metadata(METADATA_NAME, rec_frames.afford_metadata())
                writer.add_schema_text(FRAME_MSGTYPE, frame_msgdef())
                writer.add_schema_text(POINTS_MSGTYPE, POINTCLOUD2_MSGDEF)
                frames = islice(rec_frames.depth_frames(stride=stride), max_frames)
                pending = next(frames, None)
                bar = _progress(progress, _frame_total(rec_frames, stride, max_frames))

                def process(frame: DepthFrame) -> None:
                    nonlocal messages_out
                    result = pipeline.run(frame)
                    t0 = time.perf_counter()
                    points_cdr, frame_cdr = _encode(result, label_fields)
                    t_log = frame.log_time_ns
                    writer.write(
                        topic=POINTS_TOPIC,
                        msgtype=POINTS_MSGTYPE,
                        cdr=points_cdr,
                        log_time_ns=t_log,
                    )
                    writer.write(
                        topic=FRAME_TOPIC, msgtype=FRAME_MSGTYPE, cdr=frame_cdr, log_time_ns=t_log
                    )
                    messages_out += 2
                    result.timings_ms["write"] = (time.perf_counter() - t0) * 1e3
                    if logger is not None:
                        _log_rrd(logger, result)
                    for s in STAGES:
                        stage_ms[s].append(result.timings_ms.get(s, 0.0))
                    for o in result.objects:
                        dominant.setdefault(o.id, []).append(
                            (o.dominant_label, o.dominant_fraction)
                        )
                    objects_per_frame.append(len(result.objects))
                    if on_frame is not None:
                        on_frame(result)
                    bar.update(1)

                for msg in rec_msgs.messages():
                    if msg.topic in (POINTS_TOPIC, FRAME_TOPIC):
                        continue  # an earlier infer's output: replaced by this run's
                    # Frames go out after every message up to their own log time.
                    while pending is not None and pending.log_time_ns < msg.log_time_ns:
                        process(pending)
                        pending = next(frames, None)
                    writer.write_message(msg)
                    messages_in += 1
                    messages_out += 1
                while pending is not None:
                    process(pending)
                    pending = next(frames, None)
                bar.close()
            if not objects_per_frame:
                raise RecordingError(
                    f"{src} has no depth frames to run on (depth topic "
                    f"{rec_frames.depth_topics[0] if rec_frames.depth_topics else '?'})"
                )
        except BaseException:
            if logger is not None:
                logger.abort()
            raise
        if logger is not None:
            logger.close()
    if logger is not None and logger.stream_error:  # the MCAP and .rrd are in place
        raise OutputError(f"wrote {dst}, but {logger.stream_error}")

    return InferSummary(
        src=src,
        dst=dst,
        rrd=Path(rrd) if rrd is not None else None,
        labels=query,
        frames=len(objects_per_frame),
        objects_per_frame=objects_per_frame,
        median_ms={s: float(np.median(v)) if v else 0.0 for s, v in stage_ms.items()},
        dominant=_dominant(dominant),
        messages_in=messages_in,
        messages_out=messages_out,
        wall_s=time.perf_counter() - started,
        viewer=logger.url if logger is not None else None,
    )


def _dominant(seen: dict[int, list[tuple[str, float]]]) -> dict[int, tuple[str, float, int]]:
    out = {}
    for oid, items in seen.items():
        names = [n for n, _ in items]
        best = max(set(names), key=names.count)
        share = float(np.mean([s for n, s in items if n == best]))
        out[oid] = (best, share, len(items))
    return out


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
) -> Any:
    """Return a RerunLogger writing ``rrd`` and/or streaming live, or None when neither."""
    if rrd is None and connect is None and not spawn:
        return None
    from afford_logs.viz.logger import RerunLogger

    if rrd is not None and Path(rrd).resolve() == src.resolve():
        raise OutputError(f"--rrd {rrd} is the input recording; choose another path")
    return RerunLogger(
        labels, rrd, force=force, recording_name=src.stem, connect=connect, spawn=spawn
    )


def _log_rrd(logger: Any, result: FrameResult) -> None:
    boxes = {int(o.id): (o.box_min, o.box_max) for o in result.objects}
    logger.log_frame(
        result.frame,
        object_points=result.object_points,
        object_ids=result.object_ids,
        affordance_ids=result.affordance_ids,
        scores=result.scores,
        boxes=boxes,
        timings_ms=result.timings_ms,
    )
