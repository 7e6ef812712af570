"""``recover``: every complete message of a damaged recording, rewritten into a sound one.

What ``rosbag reindex`` and ``mcap recover`` do, for the containers afford-logs reads:

- a ROS 1 bag without its index (a recording stopped by a crash) or cut short:
  :mod:`afford_logs.io.recover_bag` walks it record by record; a new bag gets every complete
  message up to the damage (and after it, from the next chunk that parses);
- an MCAP without summary or footer, or with damaged chunks: :mod:`afford_logs.io.recover_mcap`
  keeps every chunk that decompresses and matches its CRC, and every message outside chunks;
- a rosbag2 folder whose metadata.yaml is missing or stale, or a ``.db3`` SQLite refuses:
  the storage files are read again (SQLite when it accepts the file, else page by page with
  :mod:`afford_logs.io.recover_sqlite`) and a new folder (or ``.db3``) is written with its
  own metadata.yaml.

The output is written under a temporary name and renamed when complete; the input is only
read. The summary counts, per topic, the messages kept and those known to be lost (from the
file's own indexes), and says where the damage was.
"""

from __future__ import annotations

import mmap
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from afford_logs.errors import OutputError, RecordingError
from afford_logs.inputs import check_input


@dataclass
class TopicTally:
    """Messages of one topic: kept in the output, and known to be lost."""

    topic: str
    msgtype: str
    kept: int = 0
    lost: int = 0


def note_garbage(
    scan: Any, start: int, resume: int | None, size: int, err: Exception
) -> int | None:
    """Record bytes ``start``..``resume`` (or the end) of a scan as damage of unknown loss.

    ``scan`` is a bag or MCAP scan (its ``damage`` list and ``unknown_loss`` flag); returns
    where the walk resumes, None when no later record start was found.
    """
    scan.damage.append(
        f"bytes {start}..{resume if resume is not None else size} are not records ({err})"
    )
    scan.unknown_loss = True
    return resume


@dataclass
class RecoverSummary:
    """What ``recover`` kept and lost, per topic, and where the input was damaged."""

    src: Path
    dst: Path
    container: str  # "ROS 1 bag", "MCAP", "rosbag2 (sqlite3)", "rosbag2 (mcap)"
    topics: list[TopicTally] = field(default_factory=list)
    damage: list[str] = field(default_factory=list)
    unattributed: int = 0  # messages whose connection / channel / topic record is lost
    unknown_loss: bool = False  # more may be lost than the counts say (no index survived)
    wall_s: float = 0.0

    @property
    def kept(self) -> int:
        return sum(t.kept for t in self.topics)

    @property
    def lost(self) -> int:
        return sum(t.lost for t in self.topics) + self.unattributed

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        return {
            "src": str(self.src),
            "dst": str(self.dst),
            "container": self.container,
            "kept": self.kept,
            "lost": self.lost,
            "lost_unknown": self.unknown_loss,
            "unattributed": self.unattributed,
            "topics": [vars(t) for t in self.topics],
            "damage": self.damage,
            "wall_s": self.wall_s,
        }


class _Tally:
    """Counts kept messages per stream key and turns them into :class:`TopicTally` rows."""

    def __init__(self) -> None:
        self.names: dict[Any, tuple[str, str]] = {}  # key -> (topic, type)
        self.kept: dict[Any, int] = {}
        self.unattributed = 0

    def stream(self, key: Any, topic: str, msgtype: str) -> None:
        self.names.setdefault(key, (topic, msgtype))
        self.kept.setdefault(key, 0)

    def keep(self, key: Any) -> None:
        self.kept[key] = self.kept.get(key, 0) + 1

    def rows(self, expected: dict[Any, int] | None, lost: dict[Any, int]) -> list[TopicTally]:
        """One row per topic and type. ``expected``: counts of an intact index (then lost =
        expected - kept); else ``lost``: the losses the surviving chunk indexes show."""
        by_topic: dict[tuple[str, str], TopicTally] = {}
        for key, (topic, msgtype) in self.names.items():
            row = by_topic.setdefault((topic, msgtype), TopicTally(topic, msgtype))
            kept = self.kept.get(key, 0)
            row.kept += kept
            if expected is not None:
                row.lost += max(0, expected.get(key, kept) - kept)
            else:
                row.lost += lost.get(key, 0)
        return sorted(by_topic.values(), key=lambda r: r.topic)


@contextmanager
def _mapped(path: Path) -> Iterator[Any]:
    """The file's bytes, memory-mapped (read only; an empty file gives b"")."""
    with path.open("rb") as f:
        if path.stat().st_size == 0:
            yield b""
            return
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            yield buf


def recover_recording(*, src: str | Path, dst: str | Path, force: bool = False) -> RecoverSummary:
    """Write every complete message of the damaged recording ``src`` into ``dst``.

    ``src`` is a ROS 1 ``.bag``, an ``.mcap``, a rosbag2 ``.db3`` or a rosbag2 folder;
    ``dst`` takes the same form (same extension; a folder for a folder).

    Raises:
        RecordingError: ``src`` is missing, not a recording, or nothing in it can be read.
        OutputError: ``dst`` does not fit ``src``, exists without ``force``, is the input.
    """
    src, dst = Path(src), Path(dst)
    if not src.exists():
        raise RecordingError(f"recording {src} does not exist")
    check_input(src, what="recording", error=RecordingError)
    kind = "folder" if src.is_dir() else src.suffix
    if kind not in ("folder", ".bag", ".mcap", ".db3"):
        raise RecordingError(
            f"{src} is not a recording: expected a .bag, .mcap, .db3 file or a rosbag2 folder"
        )
    if (kind == "folder" and dst.suffix) or (kind != "folder" and dst.suffix != kind):
        want = "a folder name without an extension" if kind == "folder" else f"a {kind} name"
        raise OutputError(f"output {dst} does not fit the input {src.name}: give {want}")
    started = time.perf_counter()
    if kind == ".bag":
        from afford_logs.io.recover_writers import recover_bag

        summary = recover_bag(src, dst, force=force)
    elif kind == ".mcap":
        from afford_logs.io.recover_writers import recover_mcap

        summary = recover_mcap(src, dst, force=force)
    else:
        from afford_logs.io.recover_writers import recover_rosbag2

        summary = recover_rosbag2(src, dst, force=force)
    summary.wall_s = time.perf_counter() - started
    return summary
