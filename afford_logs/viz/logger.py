"""``RerunLogger``: one Rerun recording of a run, frame by frame (used by ``infer --rrd`` and ``view``).

Importing this module is cheap; rerun itself is imported when a logger is created.
"""

from __future__ import annotations

import contextlib
import shutil
import threading
import time
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.atomic import out_of_space
from afford_logs.errors import AffordLogsError, OutputError
from afford_logs.summary import dominant_labels
from afford_logs.types import DepthFrame, FramePrediction, Intrinsics
from afford_logs.viz import live

if TYPE_CHECKING:
    import rerun as rr

APPLICATION_ID = "afford-logs"
#: seconds per flush round, and without progress before a flush counts as stuck
FLUSH_ROUND_S = 1.0
FLUSH_STALL_S = 20.0
#: seconds abort waits for Rerun to let go of its sinks
DISCONNECT_S = 5.0


def _file_sink_failed(err: BaseException) -> bool:
    """Whether a flush error comes from Rerun's file writer (not from a live viewer)."""
    text = str(err).lower()
    return "file" in text or out_of_space(err)


def _why(err: BaseException, tmp: Path) -> str:
    """Say why the .rrd failed: a full disk when its folder has (almost) no space left."""
    try:
        free = shutil.disk_usage(tmp.parent).free
    except OSError:
        free = None
    if out_of_space(err) or (free is not None and free < 1 << 20):
        return "no space left on its device"
    return " ".join(str(err).split())[:200]


class RerunLogger:
    """Write a Rerun recording of a run: static camera and class table, then frame by frame.

    Per frame: :meth:`start_frame`, then what the frame has: :meth:`log_depth_frame` (or
    :meth:`log_depth` / :meth:`log_color`), :meth:`log_cloud`, :meth:`log_prediction`.

    ``labels`` are the query labels of the run (``none`` included) in the order that
    ``affordance_ids`` index. ``path`` is the ``.rrd`` to write: it is written under a temporary
    name in the same folder and renamed by :meth:`close`; :class:`OutputError` when it exists and
    ``force`` is false. The frames can also (or instead) stream live: ``spawn=True`` starts a
    native viewer on ``spawn_port`` (or uses the one already listening there), ``connect`` is a
    running viewer's address (see :func:`afford_logs.viz.live.grpc_url`), checked to listen
    before anything is sent. A stream that breaks mid-run does not stop the run: :meth:`close`
    sets :attr:`stream_error`, and the caller reports it once its own outputs are in place.
    """

    def __init__(
        self,
        labels: Sequence[str],
        path: str | Path | None,
        *,
        recording_name: str | None = None,
        force: bool = False,
        spawn: bool = False,
        connect: str | None = None,
        spawn_port: int = live.DEFAULT_PORT,
    ) -> None:
        import rerun as rr

        from afford_logs.atomic import atomic_output
        from afford_logs.viz import log

        if not labels:
            raise AffordLogsError("RerunLogger needs at least one label")
        if path is None and not spawn and connect is None:
            raise OutputError(
                "RerunLogger needs an .rrd path, spawn=True or a viewer to connect to"
            )
        self.url = live.check_live(connect=connect, spawn=spawn)
        if spawn:
            self.url = f"rerun+http://127.0.0.1:{spawn_port}/proxy"
        self.stream_error: str | None = None
        self.labels = tuple(labels)
        self.path = Path(path) if path is not None else None
        self._log = log
        self._stack = contextlib.ExitStack()
        self._closed = False
        self._static_cameras: dict[str, Intrinsics] = {}
        self._frames = 0
        self.rec: rr.RecordingStream = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
        # Only the recording's own clocks: no wall-clock "log_time" / "log_tick" of this process.
        self.rec.set_log_time_enabled(False)
        self.rec.set_log_tick_enabled(False)
        # The layout depends on what the first frame holds (a calibrated colour camera, a cloud),
        # so the blueprint is sent after it (see _send_blueprint), not with the sink.
        self._blueprint_sent = False
        self._color_calibrated = True
        self._cloud_logged = False
        self._scores_logged = False
        self._timings_logged = False
        self._images_logged: set[str] = set()
        sinks: list[Any] = []
        self._tmp: Path | None = None  # the .rrd being written, under its temporary name
        if self.path is not None:
            if self.path.suffix.lower() != ".rrd":
                raise OutputError(f"Rerun output {self.path} must end in .rrd")
            tmp = self._stack.enter_context(atomic_output(self.path, force=force))
            self._tmp = tmp
            sinks.append(rr.FileSink(str(tmp)))
        if spawn:
            # Rerun's spawn: a viewer already listening on the port is used, else one starts
            rr.spawn(port=spawn_port, connect=False, recording=self.rec)
        if self.url is not None:
            sinks.append(rr.GrpcSink(self.url))
        self.rec.set_sinks(*sinks)
        self.rec.send_recording_name(
            recording_name or (self.path.stem if self.path is not None else APPLICATION_ID)
        )
        log.log_annotation_context(self.rec, labels=self.labels)

    # ------------------------------------------------------------------ frames

    def start_frame(self, *, index: int, log_time_ns: int) -> None:
        """Start a frame: what is logged next is at this frame index and log time."""
        if self._frames == 1:
            self._send_blueprint()
        self._log.set_frame_time(self.rec, frame_index=index, log_time_ns=log_time_ns)
        self._frames += 1

    def log_depth_frame(self, frame: DepthFrame) -> None:
        """Log a depth frame's depth image, and its colour image when it has one."""
        self.log_depth(frame.depth_m, intrinsics=frame.intrinsics)
        if frame.color is not None:
            self.log_color(
                frame.color, intrinsics=frame.color_intrinsics, T_color_depth=frame.T_color_depth
            )

    def log_cloud(
        self, points_cam: NDArray[np.float32], *, rgb: NDArray[np.uint8] | None = None
    ) -> None:
        """Log the frame's whole cloud (N, 3): grey, or its colours ``rgb`` (N, 3) uint8."""
        self._log.log_cloud(self.rec, points_cam=points_cam, rgb=rgb)
        self._cloud_logged = True

    def log_prediction(self, prediction: FramePrediction) -> None:
        """Log a frame's predictions: object points by label, one box per object, the score
        colourings of every label, the object count and the stage timings.

        The prediction's ``affordance_ids`` and ``scores`` index this logger's labels. Boxes are
        the objects' own when the prediction lists every object, else computed from the points.
        """
        log = self._log
        rec = self.rec
        L = len(self.labels)
        pts = np.asarray(prediction.points, dtype=np.float32).reshape(-1, 3)
        m = len(pts)
        scores = np.asarray(prediction.scores, dtype=np.float32)
        if scores.shape != (m, L):
            raise AffordLogsError(
                f"scores have shape {scores.shape}, expected ({m}, {L}) for {L} labels"
            )
        aid = np.asarray(prediction.affordance_ids, dtype=np.int64)
        if aid.shape != (m,):
            raise AffordLogsError(f"affordance_ids have shape {aid.shape}, expected ({m},)")
        if m and (aid.min() < 0 or aid.max() >= L):
            raise AffordLogsError(f"affordance_ids outside 0..{L - 1} (the {L} labels)")
        oid = np.asarray(prediction.object_ids, np.int64)
        log.log_object_points(rec, points_cam=pts, affordance_ids=aid)
        ids, dom, share = dominant_labels(self.labels, object_ids=oid, label_ids=aid)
        boxes = {o.id: (o.box_min, o.box_max) for o in prediction.objects}
        if all(int(i) in boxes for i in ids):
            lo = np.array([boxes[int(i)][0] for i in ids], np.float32).reshape(-1, 3)
            hi = np.array([boxes[int(i)][1] for i in ids], np.float32).reshape(-1, 3)
        else:
            lo, hi = log.object_boxes(points_cam=pts, object_ids=oid, ids=ids)
        log.log_boxes(
            rec,
            object_ids=ids,
            box_min=lo,
            box_max=hi,
            dominant_ids=dom,
            dominant_share=share,
            labels=self.labels,
        )
        self._log_axes(prediction)
        log.log_object_count(rec, count=int(ids.size))
        log.log_scores(rec, points_cam=pts, scores=scores, labels=self.labels)
        self._scores_logged = True
        if prediction.timings_ms:
            log.log_timings(rec, timings_ms=prediction.timings_ms)
            self._timings_logged = True

    def _log_axes(self, prediction: FramePrediction) -> None:
        """The object frame of each object that has one, half its largest box side long."""
        framed = [o for o in prediction.objects if o.R_cam_object is not None]
        sizes = [float(np.max(np.asarray(o.box_max) - np.asarray(o.box_min))) for o in framed]
        self._log.log_object_axes(
            self.rec,
            centroids=np.array([o.centroid for o in framed], np.float32).reshape(-1, 3),
            rotations=np.array([o.R_cam_object for o in framed], np.float32).reshape(-1, 3, 3),
            lengths=np.maximum(0.05, 0.5 * np.array(sizes, np.float32)),
        )

    def log_camera(
        self,
        entity: str,
        *,
        intrinsics: Intrinsics,
        T_depth_camera: NDArray[np.float64] | None,
    ) -> None:
        """Log a camera once as static data; again only if its intrinsics change."""
        if self._static_cameras.get(entity) == intrinsics:
            return
        self._log.log_camera(
            self.rec,
            entity=entity,
            intrinsics=intrinsics,
            T_parent_camera=T_depth_camera if T_depth_camera is not None else np.eye(4),
        )
        self._static_cameras[entity] = intrinsics

    def log_color(
        self,
        rgb: NDArray[np.uint8],
        *,
        intrinsics: Intrinsics | None,
        T_color_depth: NDArray[np.float64] | None,
    ) -> None:
        """Log the colour image: under its calibrated camera when known, else as a plain image."""
        self._images_logged.add("color")
        if intrinsics is not None and T_color_depth is not None:
            T_depth_color = np.linalg.inv(np.asarray(T_color_depth, dtype=np.float64))
            self.log_camera(
                "world/camera/color", intrinsics=intrinsics, T_depth_camera=T_depth_color
            )
            self._log.log_color_image(self.rec, entity="world/camera/color/image", rgb=rgb)
        else:
            self._log.log_color_image(self.rec, entity="images/color", rgb=rgb)
            self._color_calibrated = False

    def log_depth(
        self,
        depth_m: NDArray[np.float32],
        *,
        intrinsics: Intrinsics,
        T_world_depth: NDArray[np.float64] | None = None,
    ) -> None:
        """Log the depth image (H, W) metres under the depth camera (at the current time)."""
        self._images_logged.add("depth")
        self.log_camera("world/camera/depth", intrinsics=intrinsics, T_depth_camera=T_world_depth)
        self._log.log_depth_image(self.rec, entity="world/camera/depth/image", depth_m=depth_m)

    def _send_blueprint(self) -> None:
        if self._blueprint_sent:
            return
        self._blueprint_sent = True
        self.rec.send_blueprint(
            self._log.make_blueprint(
                labels=self.labels,
                calibrated_color=self._color_calibrated,
                depth_in_3d=not self._cloud_logged,
                scores=self._scores_logged,
                timings=self._timings_logged,
                color="color" in self._images_logged,
                depth="depth" in self._images_logged,
            )
        )

    # ------------------------------------------------------------------ lifecycle

    @property
    def frames(self) -> int:
        """Number of frames logged so far."""
        return self._frames

    def close(self) -> None:
        """Flush the recording and move the ``.rrd`` into place.

        Raises:
            OutputError: the ``.rrd`` could not be written (a full disk); it was removed.
        """
        if self._closed:
            return
        self._send_blueprint()
        try:
            self._flush()
        except RuntimeError as err:
            if self._tmp is not None and _file_sink_failed(err):
                self.abort()
                raise OutputError(
                    f"writing {self.path} failed ({_why(err, self._tmp)}); the temporary "
                    "file was removed"
                ) from err
            # a live viewer went away; the .rrd (if any) is complete
            self.stream_error = f"the Rerun viewer at {self.url} went away: {err}"
        except BaseException:
            self.abort()
            raise
        self._closed = True
        self.rec.disconnect()
        self._stack.close()

    def _flush(self) -> None:
        """Flush, waiting only while the data makes progress (a full disk must not hang).

        Rerun's ``flush()`` without a timeout blocks forever once its file writer died (a full
        disk). Flush in short rounds instead; a round that times out while the ``.rrd`` still
        grows is a slow disk, one that times out :data:`FLUSH_STALL_S` without growth is
        stuck and raises RuntimeError.
        """
        last, since = self._tmp_size(), time.monotonic()
        while True:
            started = time.monotonic()
            try:
                self.rec.flush(timeout_sec=FLUSH_ROUND_S)
                return
            except RuntimeError:
                if time.monotonic() - started < 0.9 * FLUSH_ROUND_S:
                    raise  # failed, not timed out
            size = self._tmp_size()
            if size != last:
                last, since = size, time.monotonic()
            elif time.monotonic() - since > FLUSH_STALL_S:
                raise RuntimeError(
                    f"flush made no progress for {FLUSH_STALL_S:.0f} s (file writer stalled)"
                )

    def _tmp_size(self) -> int | None:
        try:
            return self._tmp.stat().st_size if self._tmp is not None else None
        except OSError:
            return None

    def abort(self) -> None:
        """Stop writing and delete the temporary ``.rrd`` (no output appears)."""
        if self._closed:
            return
        self._closed = True
        self._disconnect_within(DISCONNECT_S)
        self._stack.__exit__(OutputError, OutputError("aborted"), None)

    def _disconnect_within(self, seconds: float) -> None:
        """Let go of the sinks, waiting at most ``seconds``.

        A file writer that died on a full disk never answers: ``disconnect()`` (and Rerun's
        flush at exit) would wait for it forever. Past the deadline the disconnect is left to
        a daemon thread and Rerun's exit hook is dropped, so that the process can still end.
        """

        def disconnect() -> None:
            with contextlib.suppress(Exception):
                self.rec.disconnect()

        worker = threading.Thread(target=disconnect, name="rerun-disconnect", daemon=True)
        worker.start()
        worker.join(seconds)
        if worker.is_alive():
            import rerun as rr

            rr.unregister_shutdown()

    def __enter__(self) -> RerunLogger:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc_info: object) -> None:
        """Close on success; abort (no ``.rrd`` appears) on an error."""
        if exc_type is None:
            self.close()
        else:
            self.abort()
