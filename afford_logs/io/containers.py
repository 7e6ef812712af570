"""Containers: ROS 1 bags, rosbag2 folders, single .db3 / .mcap files, behind one small API.

Like rosbags' readers, a container only moves bytes: ``messages()`` yields
``(topic, msgtype, log_time_ns, raw)``; decoding is :meth:`Container.decode`.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag2 import Reader as Reader2

from afford_logs.errors import AffordLogsError, RecordingError
from afford_logs.inputs import check_input, recover_hint
from afford_logs.io.layouts import Topic
from afford_logs.io.ros import register_msgdef, ros1_store, ros2_store

if TYPE_CHECKING:
    from afford_logs.io.rosbags_shim import Typestore


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split())[:300]
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


#: the first bytes of each container file (a rosbag2 folder holds .db3 or .mcap files)
MAGIC = {".bag": b"#ROSBAG V2.0\n", ".mcap": b"\x89MCAP0\r\n", ".db3": b"SQLite format 3\x00"}
_MAGIC_NAMES = {".bag": "ROS 1 bag (#ROSBAG V2.0)", ".mcap": "MCAP", ".db3": "SQLite database"}


def check_magic(path: Path) -> None:
    """Raise RecordingError when a .bag / .mcap / .db3 file does not start as one does."""
    magic = MAGIC.get(path.suffix)
    if magic is None or path.is_dir():
        return
    try:
        with path.open("rb") as f:
            head = f.read(len(magic))
    except OSError as err:
        raise RecordingError(f"recording {path} cannot be opened: {err.strerror}") from err
    if head != magic:
        state = "is empty" if not head else f"does not start like a {_MAGIC_NAMES[path.suffix]}"
        raise RecordingError(f"{path} {state}: not a recording afford-logs reads")


class Container:
    """An open recording container; use as a context manager."""

    def __init__(self, path: Path) -> None:
        self.path = path
        if not path.exists():
            raise RecordingError(f"recording {path} does not exist")
        check_input(path, what="recording", error=RecordingError)
        if path.is_dir():
            if not (path / "metadata.yaml").is_file():
                storage = sorted(p.name for p in path.glob("*.db3")) + sorted(
                    p.name for p in path.glob("*.mcap")
                )
                if storage:
                    raise RecordingError(
                        f"{path} is a rosbag2 folder without metadata.yaml (it holds "
                        f"{', '.join(storage[:3])}); {recover_hint(path)}"
                    )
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
        check_magic(path)
        try:
            self._reader = Reader1(path) if kind == "ros1" else Reader2(path)
            self._reader.open()
        except Exception as err:  # rosbags, sqlite (apsw), lz4, yaml: no common base
            self.close()
            what = "ROS 1 bag" if kind == "ros1" else "rosbag2 recording"
            raise RecordingError(
                f"{path} cannot be read as a {what} (truncated, unindexed or not a "
                f"recording: {_one_line(err)}); {recover_hint(path)}"
            ) from err
        if path.is_dir():
            self._check_metadata()
        self.typestore: Typestore = ros2_store() if self.is2 else ros1_store()
        self._conns: dict[str, list[Any]] = {}
        for conn in self._reader.connections:
            if not isinstance(conn.topic, str) or not isinstance(conn.msgtype, str):
                self.close()  # a damaged topics table (SQLite NULLs) or connection record
                raise RecordingError(
                    f"{path} lists a connection without a topic name or type "
                    f"(id {conn.id}); {recover_hint(path)}"
                )
            self._conns.setdefault(conn.topic, []).append(conn)
            msgdef = getattr(conn.msgdef, "data", "") or ""
            fmt = getattr(getattr(conn.msgdef, "format", None), "name", "MSG")
            if msgdef and fmt == "MSG":
                try:
                    register_msgdef(self.typestore, conn.msgtype, msgdef)
                except RecordingError:
                    pass  # only the messages of that type become undecodable

    def _check_metadata(self) -> None:
        """Refuse a rosbag2 folder whose metadata.yaml disagrees with its storage files.

        rosbags takes topics and counts from metadata.yaml; a stale one (a recording that was
        cut, a file copied in by hand) would make counts, progress and frame totals wrong.
        """
        said: dict[str, int] = {}
        for conn in self._reader.connections:
            said[conn.topic] = said.get(conn.topic, 0) + conn.msgcount
        held: dict[str, int] = {}
        for storage in sorted(self.path.glob("*.db3")) + sorted(self.path.glob("*.mcap")):
            try:
                with Reader2(storage) as part:
                    for conn in part.connections:
                        held[conn.topic] = held.get(conn.topic, 0) + conn.msgcount
            except Exception as err:  # a damaged storage file: recover reads what it can
                self.close()
                raise RecordingError(
                    f"{storage} in {self.path} cannot be read ({_one_line(err)}); "
                    f"{recover_hint(self.path)}"
                ) from err
        total = int(self._reader.message_count)
        if said != held or total != sum(held.values()):
            diff = sorted(t for t in said.keys() | held.keys() if said.get(t) != held.get(t))
            where = (
                f" ({diff[0]}: {said.get(diff[0], 0)} listed, {held.get(diff[0], 0)} stored)"
                if diff
                else ""
            )
            self.close()
            raise RecordingError(
                f"metadata.yaml of {self.path} is stale: it lists {total} messages, the storage "
                f"holds {sum(held.values())}{where}; {recover_hint(self.path)}"
            )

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
        count, last = 0, None
        try:
            for conn, t_ns, raw in self._reader.messages(connections=conns, start=start, stop=stop):
                count, last = count + 1, int(t_ns)
                yield conn.topic, conn.msgtype, int(t_ns), raw
        except AffordLogsError:
            raise
        except Exception as err:  # lz4/bz2/zstd, CRC, sqlite, rosbags: a damaged file
            where = f"after message {count} (log time {last} ns)" if count else "from its start"
            raise RecordingError(
                f"{self.path} is damaged {where}: {_one_line(err)}; {recover_hint(self.path)}"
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
        reader, self._reader = self._reader, None
        if reader is not None:
            try:
                reader.close()
            except Exception:  # a reader that failed half-way open has nothing more to close
                pass

    def __enter__(self) -> Container:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
