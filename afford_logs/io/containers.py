"""Containers: ROS 1 bags, rosbag2 folders, single .db3 / .mcap files, behind one small API.

Like rosbags' readers, a container only moves bytes: ``messages()`` yields
``(topic, msgtype, log_time_ns, raw)``; decoding is :meth:`Container.decode`.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag1 import ReaderError as ReaderError1
from rosbags.rosbag2 import Reader as Reader2
from rosbags.rosbag2 import ReaderError as ReaderError2

from afford_logs.errors import RecordingError
from afford_logs.io.layouts import Topic
from afford_logs.io.ros import register_msgdef, ros1_store, ros2_store

if TYPE_CHECKING:
    from afford_logs.io.rosbags_shim import Typestore


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__


class Container:
    """An open recording container; use as a context manager."""

    def __init__(self, path: Path) -> None:
        self.path = path
        if not path.exists():
            raise RecordingError(f"recording {path} does not exist")
        if path.is_dir():
            if not (path / "metadata.yaml").is_file():
                raise RecordingError(
                    f"{path} is a folder without metadata.yaml, not a rosbag2 recording"
                )
            kind = "ros2"
        elif path.suffix == ".bag":
            kind = "ros1"
        elif path.suffix in (".db3", ".mcap"):
            kind = "ros2"
        else:
            raise RecordingError(
                f"{path} is not a recording: expected a .bag, .db3, .mcap file or a rosbag2 folder"
            )
        self.kind = kind
        self.is2 = kind == "ros2"
        self.container = "mcap" if path.suffix == ".mcap" else kind
        self._reader: Any = None
        try:
            self._reader = Reader1(path) if kind == "ros1" else Reader2(path)
            self._reader.open()
        except (ReaderError1, ReaderError2, ValueError, KeyError, OSError, EOFError) as err:
            raise RecordingError(
                f"{path} cannot be read as a {'ROS 1 bag' if kind == 'ros1' else 'rosbag2 recording'}"
                f" (truncated or not a recording): {_one_line(err)}"
            ) from err
        except Exception as err:  # sqlite (apsw) and mcap parse errors have no common base
            raise RecordingError(
                f"{path} cannot be read (truncated or not a recording): {_one_line(err)}"
            ) from err
        self.typestore: Typestore = ros2_store() if self.is2 else ros1_store()
        self._conns: dict[str, list[Any]] = {}
        for conn in self._reader.connections:
            self._conns.setdefault(conn.topic, []).append(conn)
            msgdef = getattr(conn.msgdef, "data", "") or ""
            fmt = getattr(getattr(conn.msgdef, "format", None), "name", "MSG")
            if msgdef and fmt == "MSG":
                try:
                    register_msgdef(self.typestore, conn.msgtype, msgdef)
                except RecordingError:
                    pass  # only the messages of that type become undecodable

    # -------------------------------------------------------------- metadata

    @property
    def topics(self) -> list[Topic]:
        """Every topic with its type and message count, sorted by name."""
        out = []
        for topic, conns in sorted(self._conns.items()):
            out.append(Topic(topic, conns[0].msgtype, sum(c.msgcount for c in conns)))
        return out

    def msgdef(self, topic: str) -> str:
        """Return the message definition text the container stores for ``topic`` ('' if none)."""
        conns = self._conns.get(topic, [])
        return (getattr(conns[0].msgdef, "data", "") or "") if conns else ""

    @property
    def start_ns(self) -> int:
        return int(self._reader.start_time) if self.message_count else 0

    @property
    def end_ns(self) -> int:
        return int(self._reader.end_time) if self.message_count else 0

    @property
    def message_count(self) -> int:
        return int(self._reader.message_count)

    def metadata_records(self) -> dict[str, dict[str, str]]:
        """Return the MCAP metadata records of an .mcap file ({} for other containers)."""
        if self.container != "mcap":
            return {}
        from afford_logs.io.mcap_in import read_metadata

        try:
            return read_metadata(self.path)
        except RecordingError:  # an MCAP without summary: no metadata to use
            return {}

    # -------------------------------------------------------------- messages

    def messages(
        self,
        topics: Collection[str] = (),
        *,
        start: int | None = None,
        stop: int | None = None,
    ) -> Iterator[tuple[str, str, int, bytes | memoryview]]:
        """Yield ``(topic, msgtype, log_time_ns, raw)`` in log-time order; all topics when empty."""
        conns = [c for t in topics for c in self._conns.get(t, [])] if topics else []
        if topics and not conns:
            return
        try:
            for conn, t_ns, raw in self._reader.messages(connections=conns, start=start, stop=stop):
                yield conn.topic, conn.msgtype, int(t_ns), raw
        except (ReaderError1, ReaderError2, EOFError, OSError, ValueError) as err:
            raise RecordingError(
                f"{self.path} is truncated or corrupt while reading messages: {_one_line(err)}"
            ) from err

    def topic_times(self) -> dict[str, tuple[int, int, int]]:
        """Return topic -> (first log time, last log time, message count), in one pass."""
        out: dict[str, tuple[int, int, int]] = {}
        for topic, _, t_ns, _ in self.messages():
            first, _, count = out.get(topic, (t_ns, t_ns, 0))
            out[topic] = (first, t_ns, count + 1)
        return out

    def decode(self, msgtype: str, raw: bytes | memoryview, *, topic: str = "") -> Any:
        """Deserialise one message with the container's typestore."""
        try:
            if self.is2:
                return self.typestore.deserialize_cdr(raw, msgtype)
            return self.typestore.deserialize_ros1(raw, msgtype)
        except Exception as err:  # rosbags raises assorted errors on malformed data
            raise RecordingError(
                f"message of type {msgtype} on {topic or 'a topic'} cannot be decoded: "
                f"{_one_line(err)}"
            ) from err

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def __enter__(self) -> Container:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
