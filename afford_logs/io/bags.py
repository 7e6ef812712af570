"""Read RealSense-style recordings as a stream of :class:`DepthFrame` and of ROS 2 messages.

``open_recording(path)`` detects the layout (see :mod:`afford_logs.io.layouts`), resolves the
static parts once (intrinsics, depth units, extrinsics) and then streams frames lazily.
"""

from __future__ import annotations

import json
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.errors import LayoutError, RecordingError
from afford_logs.io.camera import (
    extrinsics_from_sdk_string,
    intrinsics_from_sdk_string,
    matrix_from_rs_extrinsics,
)
from afford_logs.io.containers import Container
from afford_logs.io.images import (
    color_to_rgb,
    depth_to_metres,
    ground_truth_of,
    image_from_msg,
    is_color_encoding,
    parse_ros1_image,
    trailing_depth_units,
)
from afford_logs.io.imu import AccelSamples, accel_rotation
from afford_logs.io.layouts import (
    METADATA_NAME,
    Layout,
    StreamSpec,
    Topic,
    color_info_out,
    detect_layout,
    specs_from_metadata,
    stream_specs,
)
from afford_logs.io.messages import RosMessage, ros2_messages
from afford_logs.io.ros_msgs import (
    ImageMsg,
    TfEdge,
    intrinsics_from_camera_info,
    lookup_transform,
    tf_edges,
    transform_matrix,
)
from afford_logs.types import DepthFrame, Intrinsics

#: colour frames further than this from a depth frame (log time) are not paired with it
COLOR_PAIR_MAX_NS = 200_000_000


@dataclass(frozen=True)
class _Static:
    intrinsics: Intrinsics | None
    depth_scale: float
    color_intrinsics: Intrinsics | None
    T_color_depth: NDArray[np.float64] | None
    R_depth_accel: NDArray[np.float64] | None = None


class Recording:
    """An open recording in one of the :class:`Layout` s; use as a context manager.

    ``depth_topics`` lists every depth stream, primary first; :meth:`depth_frames` streams the
    primary one unless ``topics`` asks for others.
    """

    def __init__(
        self,
        path: Path,
        *,
        layout: Layout | str | None = None,
        depth_topic: str | None = None,
        intrinsics: Sequence[float] | Intrinsics | None = None,
    ) -> None:
        self.path = Path(path)
        self._c = Container(self.path)
        try:
            self._setup(layout, depth_topic, intrinsics)
        except BaseException:
            self._c.close()
            raise

    def _setup(
        self,
        layout: Layout | str | None,
        depth_topic: str | None,
        intrinsics: Sequence[float] | Intrinsics | None,
    ) -> None:
        topics = self._c.topics
        meta = self._c.metadata_records().get(METADATA_NAME)
        if layout is None:
            if meta is not None and "streams" in meta:
                layout = Layout.AFFORD_MCAP
            elif self._c.message_count == 0:
                raise RecordingError(f"recording {self.path} holds no messages")
            else:
                layout = detect_layout(topics, container=self._c.container)
                if layout is Layout.SDK_BAG and self._has_trailing_units(topics):
                    layout = Layout.SDK_BAG_249
        layout = Layout.parse(layout)
        if layout.is_ros1 != (self._c.kind == "ros1"):
            raise LayoutError(
                f"layout {layout} does not fit the container of {self.path.name} "
                f"({'ROS 1 bag' if self._c.kind == 'ros1' else 'rosbag2'})"
            )
        self.layout: Layout = layout
        #: the layout the recording was first written in (an afford-mcap's source); None unknown
        self.source_layout: Layout | None
        if layout is Layout.AFFORD_MCAP:
            specs, self.source_layout = specs_from_metadata(
                meta, depth_topic=depth_topic, name=self.path.name
            )
        else:
            specs = stream_specs(topics, layout=layout, depth_topic=depth_topic)
            self.source_layout = layout
        self.specs: list[StreamSpec] = specs
        if isinstance(intrinsics, Intrinsics) or intrinsics is None:
            self._intrinsics_override = intrinsics
        else:
            vals = [float(v) for v in intrinsics]
            if len(vals) != 4 or not all(np.isfinite(vals)) or min(vals[:2]) <= 0:
                raise RecordingError(
                    "--intrinsics takes four finite numbers fx,fy,cx,cy (fx, fy > 0)"
                )
            fx, fy, cx, cy = vals
            self._intrinsics_override = Intrinsics(0, 0, fx, fy, cx, cy)
        self._statics: dict[str, _Static] = {}

    # -------------------------------------------------------------- helpers

    def _has_trailing_units(self, topics: Sequence[Any]) -> bool:
        specs = stream_specs(topics, layout=Layout.SDK_BAG)
        for _, _, _, raw in self._c.messages([specs[0].depth_topic]):
            return bool(parse_ros1_image(raw, topic=specs[0].depth_topic).trailing)
        return False

    def _first(self, topic: str | None) -> Any:
        if not topic:
            return None
        for _, msgtype, _, raw in self._c.messages([topic]):
            return self._c.decode(msgtype, raw, topic=topic)
        return None

    def _image(
        self, topic: str, msgtype: str, raw: bytes | memoryview, spec: StreamSpec
    ) -> ImageMsg:
        if spec.image_parser == "tolerant":
            return parse_ros1_image(raw, topic=topic)
        msg = self._c.decode(msgtype, raw, topic=topic)
        if not hasattr(msg, "encoding"):
            raise RecordingError(f"topic {topic} holds {msgtype}, not sensor_msgs Image")
        return image_from_msg(msg)

    def _first_image(self, topic: str | None) -> ImageMsg | None:
        if not topic:
            return None
        for _, msgtype, _, raw in self._c.messages([topic]):
            return self._image(topic, msgtype, raw, self.specs[0])
        return None

    def _intrinsics_of(self, topic: str | None, spec: StreamSpec) -> Intrinsics | None:
        info = self._first(topic)
        if info is None:
            return None
        if spec.info_format == "sdk-string":
            return intrinsics_from_sdk_string(info.data)
        return intrinsics_from_camera_info(info)

    def _static(self, spec: StreamSpec) -> _Static:
        if spec.depth_topic in self._statics:
            return self._statics[spec.depth_topic]
        scale = spec.depth_scale
        units = self._first(spec.depth_units_topic)
        if units is not None:
            try:
                value = float(units.data)
            except (TypeError, ValueError):
                value = 0.0
            if value > 0:
                scale = float(f"{value:.7g}")  # a float32 option: 0.0010000000475 -> 0.001
        static = _Static(
            intrinsics=self._intrinsics_of(spec.info_topic, spec),
            depth_scale=scale,
            color_intrinsics=self._intrinsics_of(spec.color_info_topic, spec),
            T_color_depth=self._extrinsics(spec),
            R_depth_accel=accel_rotation(spec, self._first, self._tf_lookup, sdk=self.from_sdk),
        )
        self._statics[spec.depth_topic] = static
        return static

    def _extrinsics(self, spec: StreamSpec) -> NDArray[np.float64] | None:
        if spec.T_color_depth is not None:
            return np.asarray(spec.T_color_depth, dtype=np.float64).reshape(4, 4)
        if spec.extrinsics == "identity":
            return np.eye(4)
        if spec.extrinsics in ("sdk-tf", "sdk-string"):
            # each stream's pose relative to the device's reference stream (the depth one)
            T_color_ref = self._sdk_pose(spec.color_tf_topic, spec)
            if T_color_ref is None:
                return None
            T_depth_ref = self._sdk_pose(spec.depth_tf_topic, spec)
            T_ref = T_depth_ref if T_depth_ref is not None else np.eye(4)
            return np.asarray(T_color_ref @ np.linalg.inv(T_ref), dtype=np.float64)
        if spec.extrinsics == "ros":
            ext = self._first(spec.extrinsics_topic)
            if ext is not None:
                return matrix_from_rs_extrinsics(ext.rotation, ext.translation)
            return self._tf_static_extrinsics(spec)
        return None

    def _sdk_pose(self, topic: str | None, spec: StreamSpec) -> NDArray[np.float64] | None:
        msg = self._first(topic)
        if msg is None:
            return None
        if spec.extrinsics == "sdk-string":
            return extrinsics_from_sdk_string(msg.data)
        return transform_matrix(msg.translation, msg.rotation)

    def _tf_static_extrinsics(self, spec: StreamSpec) -> NDArray[np.float64] | None:
        """T_color_depth through the ``/tf_static`` tree, from the images' header frames."""
        depth = self._first_image(spec.depth_topic)
        color = self._first_image(spec.color_topic)
        if depth is None or color is None or not depth.frame_id or not color.frame_id:
            return None
        return self._tf_lookup(target=color.frame_id, source=depth.frame_id)

    def _tf_lookup(self, *, target: str, source: str) -> NDArray[np.float64] | None:
        """T_target_source through the recording's ``/tf_static`` tree, or None."""
        edges = [
            edge
            for _, msgtype, _, raw in self._c.messages(["/tf_static"])
            for edge in tf_edges(self._c.decode(msgtype, raw, topic="/tf_static"))
        ]
        return lookup_transform(edges, target=target.lstrip("/"), source=source.lstrip("/"))

    def _frame_name(self, spec_topic: str, header_frame: str) -> str:
        if self.from_sdk:
            # SDK headers carry a sensor index ("0"), not a frame: name the frame by the stream
            parts = spec_topic.split("/")
            return parts[3] if len(parts) > 3 else header_frame
        return header_frame

    # -------------------------------------------------------------- public API

    @property
    def from_sdk(self) -> bool:
        """The recording is, or was converted from, a RealSense SDK recording."""
        return self.source_layout is not None and self.source_layout.is_sdk

    @property
    def topics(self) -> list[Topic]:
        """Every topic of the recording with its type and message count."""
        return self._c.topics

    @property
    def start_ns(self) -> int:
        """Log time of the first message (ns)."""
        return self._c.start_ns

    @property
    def depth_topics(self) -> list[str]:
        """Every depth stream of the recording, primary first."""
        return [s.depth_topic for s in self.specs]

    def spec(self, topic: str | None = None) -> StreamSpec:
        """Return the StreamSpec of ``topic`` (the primary stream when None)."""
        for s in self.specs:
            if topic is None or s.depth_topic == topic:
                return s
        raise LayoutError(f"{topic} is not a depth stream of {self.path.name}")

    def intrinsics(self, topic: str | None = None) -> Intrinsics:
        """Return the depth intrinsics of a stream (the primary when None).

        Raises:
            RecordingError: the recording has no usable camera_info and none was given.
        """
        spec = self.spec(topic)
        static = self._static(spec)
        override = self._intrinsics_override
        if override is not None:
            w, h = self._resolution(spec)
            return replace(override, width=w, height=h)
        if static.intrinsics is None:
            where = spec.info_topic or f"{spec.depth_topic.rsplit('/', 1)[0]}/camera_info"
            state = "has no usable K" if spec.info_topic else "is missing"
            raise RecordingError(
                f"camera_info topic {where} {state} for depth topic {spec.depth_topic}; "
                "give the intrinsics with --intrinsics fx,fy,cx,cy"
            )
        return static.intrinsics

    def _resolution(self, spec: StreamSpec) -> tuple[int, int]:
        for topic, msgtype, _, raw in self._c.messages([spec.depth_topic]):
            img = self._image(topic, msgtype, raw, spec)
            return img.width, img.height
        return 0, 0

    def depth_scale(self, topic: str | None = None) -> float:
        """Return metres per raw depth unit of a stream."""
        return self._static(self.spec(topic)).depth_scale

    def depth_frames(
        self,
        *,
        stride: int = 1,
        start_ns: int | None = None,
        end_ns: int | None = None,
        topics: Sequence[str] | None = None,
    ) -> Iterator[DepthFrame]:
        """Yield depth frames in log-time order.

        ``start_ns`` / ``end_ns`` are offsets from the recording's first message (log time);
        ``stride`` keeps every n-th frame of each stream; ``topics`` picks depth streams
        (default: the primary one). Colour is attached from the colour frame nearest in log time
        (within 0.2 s); ground truth from the ground-truth images with the same header stamp.
        """
        if stride < 1:
            raise RecordingError(f"stride must be >= 1, got {stride}")
        if self.layout is Layout.AFFORD_MCAP and not self.specs:
            raise LayoutError(
                f"{self.path.name} carries no depth images (converted with --points-only)"
            )
        specs = [self.spec(t) for t in topics] if topics else [self.specs[0]]
        origin = self._c.start_ns
        start = origin + start_ns if start_ns is not None else None
        stop = origin + end_ns + 1 if end_ns is not None else None
        ctx = {}
        wanted: set[str] = set()
        for spec in specs:
            intr = self.intrinsics(spec.depth_topic)
            ctx[spec.depth_topic] = (spec, intr, self._static(spec))
            wanted |= {
                t
                for t in (
                    spec.depth_topic,
                    spec.color_topic,
                    spec.gt_object_topic,
                    spec.gt_affordance_topic,
                    spec.accel_topic,
                )
                if t
            }
        accels = AccelSamples(s.accel_topic for s, _, _ in ctx.values())
        colors: dict[str, deque[tuple[int, str, bytes]]] = {}
        gts: dict[str, deque[tuple[int, ImageMsg]]] = {}
        pending: dict[str, tuple[int, int, str, bytes]] = {}
        counts: dict[str, int] = {}
        # start is applied here, not in the container, so frame indices count from the first frame
        for topic, msgtype, t_ns, raw in self._c.messages(sorted(wanted), stop=stop):
            if start is not None and t_ns < start - COLOR_PAIR_MAX_NS:
                if topic in ctx:
                    counts[topic] = counts.get(topic, 0) + 1
                continue
            if topic in accels.topics:
                accels.add(topic, t_ns, self._c.decode(msgtype, raw, topic=topic))
                continue
            if topic in ctx:
                if topic in pending:
                    yield self._make_frame(pending.pop(topic), ctx[topic], colors, gts, accels)
                index = counts.get(topic, 0)
                counts[topic] = index + 1
                if start is not None and t_ns < start:
                    continue
                if index % stride == 0:
                    pending[topic] = (index, t_ns, msgtype, bytes(raw))
                continue
            spec0 = next(s for s, _, _ in ctx.values())
            if any(topic == s.color_topic for s, _, _ in ctx.values()):
                colors.setdefault(topic, deque(maxlen=4)).append((t_ns, msgtype, bytes(raw)))
            else:
                img = self._image(topic, msgtype, raw, spec0)
                gts.setdefault(topic, deque(maxlen=8)).append((img.stamp_ns, img))
        for topic in list(pending):
            yield self._make_frame(pending.pop(topic), ctx[topic], colors, gts, accels)

    def _make_frame(
        self,
        item: tuple[int, int, str, bytes],
        context: tuple[StreamSpec, Intrinsics, _Static],
        colors: dict[str, deque[tuple[int, str, bytes]]],
        gts: dict[str, deque[tuple[int, ImageMsg]]],
        accels: AccelSamples,
    ) -> DepthFrame:
        index, t_ns, msgtype, raw = item
        spec, intr, static = context
        img = self._image(spec.depth_topic, msgtype, raw, spec)
        scale = static.depth_scale
        if spec.image_parser == "tolerant":
            units = trailing_depth_units(img)
            scale = float(f"{units:.7g}") if units else scale
        depth = depth_to_metres(img, scale=scale, topic=spec.depth_topic)
        if depth.shape != (intr.height, intr.width) and intr.width:
            raise RecordingError(
                f"depth image on {spec.depth_topic} is {img.width}x{img.height} but its "
                f"camera_info says {intr.width}x{intr.height}"
            )
        color = color_intr = None
        color_frame = None
        if spec.color_topic and colors.get(spec.color_topic):
            c_t, c_type, c_raw = min(colors[spec.color_topic], key=lambda c: abs(c[0] - t_ns))
            if abs(c_t - t_ns) <= COLOR_PAIR_MAX_NS and static.color_intrinsics is not None:
                cimg = self._image(spec.color_topic, c_type, c_raw, spec)
                color = color_to_rgb(cimg, topic=spec.color_topic)
                if color is not None:
                    color_intr = static.color_intrinsics
                    color_frame = spec.color_frame_id or self._frame_name(
                        spec.color_topic, cimg.frame_id
                    )
        gt = ground_truth_of(spec.gt_object_topic, spec.gt_affordance_topic, gts, img.stamp_ns)
        return DepthFrame(
            index=index,
            topic=spec.depth_topic,
            frame_id=self._frame_name(spec.depth_topic, img.frame_id),
            stamp_ns=img.stamp_ns,
            log_time_ns=t_ns,
            depth_m=depth,
            intrinsics=intr,
            depth_scale=scale,
            color=color,
            color_intrinsics=color_intr,
            color_frame_id=color_frame,
            T_color_depth=static.T_color_depth if color is not None else None,
            ground_truth=gt,
            accel_mps2=accels.mean(spec.accel_topic, t_ns, static.R_depth_accel),
        )

    def messages(self) -> Iterator[RosMessage]:
        """Yield every message in log-time order, converted to its ROS 2 type (CDR)."""
        return ros2_messages(self._c, tolerant_images=self.layout is Layout.SDK_BAG_249)

    def afford_metadata(self, *, camera_info_written: bool = False) -> dict[str, str]:
        """Return the MCAP metadata record that lets an afford-mcap reader find the streams.

        Writers of MCAP files that carry this recording's messages (convert, infer) add it as
        record ``afford-logs`` (:data:`METADATA_NAME`) so that ``open_recording`` reads their
        output as layout ``afford-mcap``: depth frames come from the carried depth images, with
        the intrinsics, depth scale and extrinsics resolved here. ``camera_info_written``: the
        writer adds a ROS 2 CameraInfo per stream on ``spec.camera_info_out`` (convert does).
        """
        streams = []
        for spec in self.specs:
            static = self._static(spec)
            T = static.T_color_depth
            color_info = spec.color_info_topic
            info_topic, info_format = spec.info_topic, spec.info_format
            if camera_info_written:
                info_topic, info_format = spec.camera_info_out, "camera_info"
                color_info = color_info_out(spec, source=self.source_layout) or color_info
            color_frame = spec.color_frame_id
            if color_frame is None and self.from_sdk and spec.color_topic:
                color_frame = self._frame_name(spec.color_topic, "")
            streams.append(
                replace(
                    spec,
                    info_topic=info_topic,
                    info_format=info_format,
                    image_parser="rosbags",  # carried images are standard ROS 2 CDR
                    color_info_topic=color_info,
                    extrinsics="given" if T is not None else "none",
                    depth_units_topic=None,
                    depth_scale=static.depth_scale,
                    T_color_depth=_flat(T),
                    color_frame_id=color_frame,
                    R_depth_accel=_flat(static.R_depth_accel),  # resolved: the topics are not read
                ).to_dict()
            )
        return {
            "source_layout": self.source_layout or "",
            "source": self.path.name,
            "streams": json.dumps(streams),
        }

    def info(self) -> dict[str, Any]:
        """Return a JSON-able summary: layout, streams, resolution, intrinsics, depth scale, times."""
        per_topic = self._c.topic_times()
        streams = []
        for t in self._c.topics:
            first, last, count = per_topic.get(t.topic, (0, 0, 0))
            rate = (count - 1) / ((last - first) / 1e9) if count > 1 and last > first else None
            streams.append(
                {
                    "topic": t.topic,
                    "type": t.msgtype,
                    "count": count,
                    "rate_hz": round(rate, 3) if rate else None,
                }
            )
        out: dict[str, Any] = {
            "path": str(self.path),
            "layout": self.layout,
            "source_layout": self.source_layout or "",
            "streams": streams,
            "depth_topics": self.depth_topics,
            "duration_s": (self._c.end_ns - self._c.start_ns) / 1e9,
            "first_log_time_ns": self._c.start_ns,
            "last_log_time_ns": self._c.end_ns,
        }
        if not self.specs:
            out["depth_frames"] = 0
            return out
        spec = self.specs[0]
        static = self._static(spec)
        stamps = [
            self._image(tp, mt, raw, spec).stamp_ns
            for tp, mt, _, raw in self._c.messages([spec.depth_topic])
        ]
        w, h = self._resolution(spec)
        out["resolution"] = [w, h]
        intr = static.intrinsics or (self.intrinsics() if self._intrinsics_override else None)
        out["intrinsics"] = (
            {
                "fx": intr.fx,
                "fy": intr.fy,
                "cx": intr.cx,
                "cy": intr.cy,
                "width": intr.width,
                "height": intr.height,
                "model": intr.distortion_model,
            }
            if intr
            else None
        )
        out["camera_info_topic"] = spec.info_topic
        out["depth_scale"] = static.depth_scale
        out["depth_frames"] = len(stamps)
        out["first_stamp_ns"] = stamps[0] if stamps else None
        out["last_stamp_ns"] = stamps[-1] if stamps else None
        out["color_topic"] = spec.color_topic
        out["ground_truth"] = bool(spec.gt_object_topic and spec.gt_affordance_topic)
        out["accel_topic"] = spec.accel_topic
        return out

    def color_edge(self, topic: str | None = None) -> TfEdge | None:
        """Return ``(depth frame, colour frame, T_depth_color)`` of a stream, for ``/tf_static``.

        The pose of the colour camera in the depth camera's frame, from the extrinsics resolved
        once per stream (no depth frame is decoded); None when the stream has no colour images
        with intrinsics, or no extrinsics.
        """
        spec = self.spec(topic)
        static = self._static(spec)
        if static.T_color_depth is None or static.color_intrinsics is None:
            return None
        color = self._first_image(spec.color_topic)
        depth = self._first_image(spec.depth_topic)
        if color is None or depth is None or not is_color_encoding(color.encoding):
            return None
        color_frame = spec.color_frame_id or self._frame_name(
            spec.color_topic or "", color.frame_id
        )
        if not color_frame:
            return None
        T_depth_color = np.linalg.inv(np.asarray(static.T_color_depth, dtype=np.float64))
        return self._frame_name(spec.depth_topic, depth.frame_id), color_frame, T_depth_color

    def close(self) -> None:
        self._c.close()

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _flat(a: NDArray[np.float64] | None) -> tuple[float, ...] | None:
    return None if a is None else tuple(float(x) for x in np.asarray(a).ravel())


def open_recording(
    path: str | Path,
    *,
    layout: Layout | str | None = None,
    depth_topic: str | None = None,
    intrinsics: Sequence[float] | Intrinsics | None = None,
) -> Recording:
    """Open a recording; the layout is detected unless given.

    ``intrinsics`` (fx, fy, cx, cy) replaces the recording's camera_info (for recordings
    without one).

    Raises:
        RecordingError: missing, truncated or not a recording.
        LayoutError: no known depth stream, or ``layout`` does not fit.
    """
    return Recording(Path(path), layout=layout, depth_topic=depth_topic, intrinsics=intrinsics)
