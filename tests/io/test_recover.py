"""recover: a damaged recording gives back exactly the messages completely written before it.

Each container is cut at 10 offsets; what recover writes is compared with an oracle computed
from the intact original by other means than recover's own scanners: where each message's
bytes lie in the file (ROS 1 bag, uncompressed MCAP), the MCAP's own chunk index, and
SQLite's own page map (``dbstat``) for a rosbag2 ``.db3``.
"""

from __future__ import annotations

import random
import shutil
import sqlite3
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from afford_logs.cli.main import main
from afford_logs.errors import OutputError, RecordingError
from afford_logs.io.recover import recover_recording

CUTS = 10


def _payloads(n: int, seed: int) -> list[bytes]:
    rng = random.Random(seed)
    return [bytes(rng.randrange(256) for _ in range(rng.randint(40, 2500))) for _ in range(n)]


def _write_two_topics(writer: Any, store: Any, *, seed: int) -> list[tuple[str, int, bytes]]:
    """Write 60 std_msgs/String payloads on /a and /b through a rosbags ``writer`` (ROS 1 or
    rosbag2): every third on /b, 10 ms apart; return them as (topic, log time ns, data)."""
    conns = {
        t: writer.add_connection(t, "std_msgs/msg/String", typestore=store) for t in ("/a", "/b")
    }
    sent = []
    for k, data in enumerate(_payloads(60, seed=seed)):
        topic = "/a" if k % 3 else "/b"
        writer.write(conns[topic], 1_000 + k * 10_000_000, data)
        sent.append((topic, 1_000 + k * 10_000_000, data))
    return sent


def _cuts(size: int, seed: int, low: int) -> list[int]:
    rng = random.Random(seed)
    return sorted(rng.randrange(low, size) for _ in range(CUTS))


# ---------------------------------------------------------------- ROS 1 bag


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[tuple[str, int, bytes]]]:
    """A bag of 60 messages on two topics in small uncompressed chunks (rosbags' writer)."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    path = tmp_path_factory.mktemp("recover") / "two.bag"
    writer = Writer(path)
    writer.chunk_threshold = 4000
    with writer:
        sent = _write_two_topics(writer, store, seed=1)
    return path, sent


def _bag_messages(path: Path) -> list[tuple[str, int, bytes]]:
    from rosbags.rosbag1 import Reader

    with Reader(path) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


def test_recover_bag_cut_at_ten_offsets(bag: tuple[Path, list], tmp_path: Path) -> None:
    path, sent = bag
    original = path.read_bytes()
    for cut in _cuts(len(original), seed=2, low=4200):  # past the bag header and first chunk
        broken = tmp_path / f"cut{cut}.bag"
        broken.write_bytes(original[:cut])
        fixed = tmp_path / f"fixed{cut}.bag"
        summary = recover_recording(src=broken, dst=fixed)
        # completely written: every byte of the message record lies before the cut
        expected = [m for m in sent if original.find(m[2]) + len(m[2]) <= cut]
        assert _bag_messages(fixed) == expected, cut
        assert summary.kept == len(expected)
        assert summary.damage and summary.unknown_loss


def test_recover_unindexed_bag_keeps_everything(bag: tuple[Path, list], tmp_path: Path) -> None:
    """A recording stopped by a crash: no index at the end, index_pos 0 in the header."""
    path, sent = bag
    data = bytearray(path.read_bytes())
    at = data.index(b"index_pos=") + len(b"index_pos=")
    index_pos = int.from_bytes(data[at : at + 8], "little")
    data[at : at + 8] = bytes(8)
    broken = tmp_path / "crashed.bag"
    broken.write_bytes(bytes(data[:index_pos]))
    res = CliRunner().invoke(main, ["info", str(broken)])
    assert res.exit_code == 1 and "afford-logs recover" in res.stderr, res.output
    fixed = tmp_path / "crashed-fixed.bag"
    res = CliRunner().invoke(main, ["recover", str(broken), "-o", str(fixed)])
    assert res.exit_code == 0, res.output
    assert "kept 60 messages" in res.output
    assert _bag_messages(fixed) == sent


# ---------------------------------------------------------------- MCAP


def _write_mcap(path: Path, *, compression: str, payloads: list[bytes]) -> list[tuple]:
    from mcap.writer import CompressionType, Writer

    sent = []
    with path.open("wb") as f:
        writer = Writer(f, chunk_size=3000, compression=CompressionType[compression])
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema(
            name="std_msgs/msg/String", encoding="ros2msg", data=b"string data"
        )
        channels = {
            t: writer.register_channel(topic=t, message_encoding="cdr", schema_id=schema)
            for t in ("/a", "/b")
        }
        for k, data in enumerate(payloads):
            topic = "/a" if k % 3 else "/b"
            t = 1_000 + k * 10_000_000
            writer.add_message(channel_id=channels[topic], log_time=t, data=data, publish_time=t)
            sent.append((topic, t, data))
        writer.add_metadata(name="note", data={"k": "v"})
        writer.finish()
    return sent


def _mcap_messages(path: Path) -> list[tuple[str, int, bytes]]:
    from mcap.reader import make_reader

    with path.open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        return [
            (c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages(log_time_order=False)
        ]


def test_recover_mcap_cut_at_ten_offsets(tmp_path: Path) -> None:
    path = tmp_path / "plain.mcap"
    sent = _write_mcap(path, compression="NONE", payloads=_payloads(60, seed=3))
    original = path.read_bytes()
    for cut in _cuts(len(original), seed=4, low=200):
        broken = tmp_path / f"cut{cut}.mcap"
        broken.write_bytes(original[:cut])
        fixed = tmp_path / f"fixed{cut}.mcap"
        recover_recording(src=broken, dst=fixed)
        expected = [m for m in sent if original.find(m[2]) + len(m[2]) <= cut]
        assert _mcap_messages(fixed) == expected, cut


def test_recover_compressed_mcap_keeps_whole_chunks(tmp_path: Path) -> None:
    """lz4 chunks: a chunk is complete or lost as a whole (the oracle: the file's chunk index)."""
    from mcap.reader import make_reader

    path = tmp_path / "lz4.mcap"
    sent = _write_mcap(path, compression="LZ4", payloads=_payloads(60, seed=5))
    original = path.read_bytes()
    with path.open("rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 5
    for cut in _cuts(len(original), seed=6, low=200):
        broken = tmp_path / f"cut{cut}.mcap"
        broken.write_bytes(original[:cut])
        fixed = tmp_path / f"fixed{cut}.mcap"
        recover_recording(src=broken, dst=fixed)
        done = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= cut]
        end = max((c.message_end_time for c in done), default=-1)
        assert _mcap_messages(fixed) == [m for m in sent if m[1] <= end], cut

    # a damaged chunk in the middle: the others are kept, and the summary says what was lost
    middle = chunks[len(chunks) // 2]
    data = bytearray(original)
    at = middle.chunk_start_offset + middle.chunk_length // 2
    data[at : at + 8] = b"\xff" * 8
    broken = tmp_path / "flipped.mcap"
    broken.write_bytes(bytes(data))
    summary = recover_recording(src=broken, dst=tmp_path / "flipped-fixed.mcap")
    lost = [m for m in sent if middle.message_start_time <= m[1] <= middle.message_end_time]
    assert _mcap_messages(tmp_path / "flipped-fixed.mcap") == [m for m in sent if m not in lost]
    assert summary.lost == len(lost) and not summary.unknown_loss
    assert any("skipped" in d for d in summary.damage)


# ---------------------------------------------------------------- rosbag2 .db3


@pytest.fixture(scope="module")
def db3(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[tuple[str, int, bytes]]]:
    """A rosbag2 .db3 (rosbags' writer) of 60 messages, some spilling onto overflow pages."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    folder = tmp_path_factory.mktemp("recover") / "bag2"
    with Writer(folder, version=8) as writer:
        sent = _write_two_topics(writer, store, seed=7)
    return folder, sent


def _db3_pages(path: Path) -> tuple[int, dict[int, int], int]:
    """(page size, message id -> highest page holding it, highest page of the topics table),
    from SQLite's own page map: leaves in b-tree order, overflow pages named by their cell."""
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    page_size = db.execute("PRAGMA page_size").fetchone()[0]
    ids = [r[0] for r in db.execute("SELECT id FROM messages ORDER BY id")]
    rows = db.execute(
        "SELECT path, pageno, pagetype, ncell FROM dbstat WHERE name='messages' ORDER BY path"
    ).fetchall()
    leaves = [(p, n, c) for p, n, kind, c in rows if kind == "leaf"]
    overflow: dict[tuple[str, int], int] = {}
    for p, n, kind, _ in rows:
        if kind == "overflow":
            cell_path = p.rsplit("+", 1)[0]
            leaf, cell = cell_path.rsplit("/", 1)[0] + "/", int(cell_path.rsplit("/", 1)[1], 16)
            overflow[(leaf, cell)] = max(overflow.get((leaf, cell), 0), n)
    last: dict[int, int] = {}
    it = iter(ids)
    for leaf_path, pageno, ncell in leaves:
        for cell in range(ncell):
            last[next(it)] = max(pageno, overflow.get((leaf_path, cell), 0))
    topics = max(r[0] for r in db.execute("SELECT pageno FROM dbstat WHERE name='topics'"))
    db.close()
    return page_size, last, topics


def _rosbag2_messages(path: Path) -> list[tuple[str, int, bytes]]:
    from rosbags.rosbag2 import Reader

    with Reader(path) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


def test_recover_db3_cut_at_ten_offsets(db3: tuple[Path, list], tmp_path: Path) -> None:
    folder, sent = db3
    storage = next(folder.glob("*.db3"))
    page_size, last_page, topics_page = _db3_pages(storage)
    original = storage.read_bytes()
    by_id = dict(enumerate(sent, start=1))
    for cut in _cuts(len(original), seed=8, low=(topics_page + 1) * page_size):
        broken = tmp_path / f"cut{cut}.db3"
        broken.write_bytes(original[:cut])
        with pytest.raises(RecordingError, match="afford-logs recover"):
            from afford_logs.io.bags import open_recording

            open_recording(broken)
        fixed = tmp_path / f"fixed{cut}.db3"
        recover_recording(src=broken, dst=fixed)
        whole = cut // page_size
        expected = [by_id[i] for i in sorted(last_page) if last_page[i] <= whole]
        assert _rosbag2_messages(fixed) == expected, cut


def test_recover_rosbag2_folder_metadata_missing_or_stale(
    db3: tuple[Path, list], tmp_path: Path
) -> None:
    folder, sent = db3
    missing = tmp_path / "missing"
    shutil.copytree(folder, missing)
    (missing / "metadata.yaml").unlink()
    stale = tmp_path / "stale"
    shutil.copytree(folder, stale)
    meta = stale / "metadata.yaml"
    meta.write_text(meta.read_text().replace("message_count: 60", "message_count: 45"))
    runner = CliRunner()
    for broken in (missing, stale):
        res = runner.invoke(main, ["info", str(broken)])
        assert res.exit_code == 1 and "afford-logs recover" in res.stderr, res.output
        fixed = tmp_path / f"{broken.name}-fixed"
        res = runner.invoke(main, ["recover", str(broken), "-o", str(fixed)])
        assert res.exit_code == 0, res.output
        assert {p.name for p in fixed.iterdir()} == {f"{fixed.name}.db3", "metadata.yaml"}
        assert _rosbag2_messages(fixed) == sent


def test_recover_refuses_bad_outputs(bag: tuple[Path, list], tmp_path: Path) -> None:
    path, _ = bag
    with pytest.raises(OutputError, match="does not fit"):
        recover_recording(src=path, dst=tmp_path / "x.mcap")
    with pytest.raises(OutputError, match="input"):
        recover_recording(src=path, dst=path)
    (tmp_path / "dir.bag").mkdir()
    with pytest.raises(OutputError, match="folder"):
        recover_recording(src=path, dst=tmp_path / "dir.bag", force=True)
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"not a bag at all")
    with pytest.raises(RecordingError, match="ROS 1 bag"):
        recover_recording(src=junk, dst=tmp_path / "junk-fixed.bag")
    assert not (tmp_path / "junk-fixed.bag").exists()
    assert not list(tmp_path.glob(".*partial"))
