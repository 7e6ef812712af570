"""The writing half of ``recover``: what the scanners found, into a new bag, MCAP or rosbag2.

Each function reads the damaged input once (memory-mapped), writes the output under a
temporary name with the container's own writer (rosbags for bags and rosbag2, mcap for MCAP)
and returns the :class:`~afford_logs.io.recover.RecoverSummary`.
"""

from __future__ import annotations

import shutil
import sqlite3
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from afford_logs.atomic import atomic_output
from afford_logs.errors import RecordingError
from afford_logs.io.recover import RecoverSummary, _mapped, _Tally


def _nothing(src: Path, what: str, err: Exception) -> RecordingError:
    return RecordingError(f"{src} cannot be recovered: {what} ({err})")


def recover_bag(src: Path, dst: Path, *, force: bool) -> RecoverSummary:
    """A ROS 1 bag: scan it (:func:`afford_logs.io.recover_bag.scan_bag`), write a new one."""
    from rosbags.rosbag1 import Writer

    from afford_logs.io.recover_bag import BadRecord, BagConnection, BagScan, scan_bag
    from afford_logs.io.ros import ros1_store

    scan, tally = BagScan(), _Tally()
    conns: dict[int, Any] = {}  # bag connection id -> output connection
    same: dict[tuple[Any, ...], Any] = {}

    with _mapped(src) as buf, atomic_output(dst, force=force, inputs=[src]) as tmp:
        writer = Writer(tmp)

        def on_connection(c: BagConnection) -> None:
            if not writer.bio:  # the compression of the first chunk, before opening
                _open_bag(writer, scan.compression)
            key = (c.topic, c.msgtype, c.msgdef, c.md5sum, c.callerid, c.latching)
            if key not in same:
                extra: dict[str, Any] = (
                    {"msgdef": c.msgdef, "md5sum": c.md5sum}
                    if c.msgdef and c.md5sum
                    else {"typestore": ros1_store()}
                )
                try:
                    same[key] = writer.add_connection(
                        c.topic, c.msgtype, callerid=c.callerid, latching=c.latching, **extra
                    )
                except Exception as err:  # a type rosbags cannot define: its messages are lost
                    scan.damage.append(f"connection {c.conn} ({c.topic}) cannot be written: {err}")
                    return
            conns[c.conn] = same[key]
            tally.stream(c.conn, c.topic, c.msgtype)

        try:
            messages = scan_bag(buf, scan, on_connection)
            for conn, t_ns, data in messages:
                out = conns.get(conn)
                if out is None:
                    tally.unattributed += 1
                    continue
                writer.write(out, t_ns, data)
                tally.keep(conn)
        except BadRecord as err:
            raise _nothing(src, "it is not a ROS 1 bag", err) from err
        if not writer.bio:
            _open_bag(writer, scan.compression)
        writer.close()
    return RecoverSummary(
        src=src,
        dst=dst,
        container="ROS 1 bag",
        topics=tally.rows(scan.expected, {}),
        damage=scan.damage,
        unattributed=tally.unattributed,
        unknown_loss=scan.unknown_loss,
    )


def _open_bag(writer: Any, compression: str) -> None:
    if compression in ("bz2", "lz4"):
        writer.set_compression(getattr(writer.CompressionFormat, compression.upper()))
    writer.open()


def recover_mcap(src: Path, dst: Path, *, force: bool) -> RecoverSummary:
    """An MCAP: scan it (:func:`afford_logs.io.recover_mcap.scan_mcap`), write a new one."""
    from mcap.writer import CompressionType, Writer

    from afford_logs.io.recover_mcap import BadRecord, Channel, McapScan, Schema, scan_mcap

    scan, tally = McapScan(), _Tally()
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    with (
        _mapped(src) as buf,
        atomic_output(dst, force=force, inputs=[src]) as tmp,
        tmp.open("wb") as stream,
    ):
        writer = Writer(stream, compression=CompressionType.LZ4)
        started = False
        try:
            for item in scan_mcap(buf, scan):
                if not started:
                    writer.start(profile=scan.profile, library=scan.library or "afford-logs")
                    started = True
                if isinstance(item, Schema):
                    schema_ids[item.id] = writer.register_schema(
                        name=item.name, encoding=item.encoding, data=item.data
                    )
                elif isinstance(item, Channel):
                    channel_ids[item.id] = writer.register_channel(
                        topic=item.topic,
                        message_encoding=item.message_encoding,
                        schema_id=schema_ids.get(item.schema_id, 0),
                        metadata=item.metadata,
                    )
                    schema = scan.schemas.get(item.schema_id)
                    tally.stream(item.id, item.topic, schema.name if schema else "")
                elif item.channel_id in channel_ids:
                    writer.add_message(
                        channel_id=channel_ids[item.channel_id],
                        log_time=item.log_time,
                        data=item.data,
                        publish_time=item.publish_time,
                        sequence=item.sequence,
                    )
                    tally.keep(item.channel_id)
                else:
                    tally.unattributed += 1
        except BadRecord as err:
            raise _nothing(src, "it is not an MCAP file", err) from err
        if not started:
            writer.start(profile=scan.profile, library=scan.library or "afford-logs")
        for name, data in scan.metadata:
            writer.add_metadata(name=name, data=data)
        for log_time, create_time, name, media, data in scan.attachments:
            writer.add_attachment(
                create_time=create_time, log_time=log_time, name=name, media_type=media, data=data
            )
        writer.finish()
    return RecoverSummary(
        src=src,
        dst=dst,
        container="MCAP",
        topics=tally.rows(scan.expected, scan.lost_in_chunks),
        damage=scan.damage,
        unattributed=tally.unattributed,
        unknown_loss=scan.unknown_loss and scan.expected is None,
    )


# ---------------------------------------------------------------- rosbag2


def _storage_files(src: Path) -> list[Path]:
    if src.is_dir():
        files = sorted(src.glob("*.db3")) + sorted(src.glob("*.mcap"))
        if not files:
            raise RecordingError(f"{src} holds no .db3 or .mcap storage file to recover from")
        return files
    return [src]


def _sql_rows(path: Path) -> tuple[dict[str, list[dict[str, Any]]], Iterator[tuple]] | None:
    """Tables and message rows through SQLite, when it finds the file sound; else None."""
    try:
        db = sqlite3.connect(f"file:{path}?mode=ro&immutable=1", uri=True)
        if db.execute("PRAGMA quick_check").fetchone() != ("ok",):
            db.close()
            return None
        tables: dict[str, list[dict[str, Any]]] = {}
        names = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        for name in ("topics", "message_definitions"):
            if name in names:
                cur = db.execute(f"SELECT * FROM {name}")  # noqa: S608 (a fixed table name)
                cols = [c[0] for c in cur.description]
                tables[name] = [dict(zip(cols, row, strict=True)) for row in cur]
        rows = db.execute("SELECT id, topic_id, timestamp, data FROM messages ORDER BY id")
    except sqlite3.Error:
        return None
    return tables, rows


def _db3_messages(
    path: Path, buf: Any, damage: list[str]
) -> tuple[dict[str, list[dict[str, Any]]], Iterator[tuple]]:
    from afford_logs.io.recover_sqlite import BadPage, Db3Scan, read_tables, scan_messages

    sound = _sql_rows(path)
    if sound is not None:
        return sound
    scan = Db3Scan()
    try:
        tables = read_tables(buf, scan)
    except BadPage as err:
        raise _nothing(path, "SQLite cannot open it and its schema page is damaged", err) from err
    damage.append(
        f"{path.name}: SQLite refuses it; its {scan.pages} whole pages were read one by one"
    )
    damage.extend(f"{path.name}: {d}" for d in scan.damage[:5])
    return tables, scan_messages(buf, scan)


class _Rosbag2Out:
    """The output rosbag2: one connection per (topic, type, QoS), counted as it is written."""

    def __init__(self, writer: Any, tally: _Tally, damage: list[str]) -> None:
        from afford_logs.io.ros import ros2_store

        self.writer = writer
        self.tally = tally
        self.damage = damage
        self.store = ros2_store()
        self.conns: dict[tuple[str, str, str], Any] = {}

    def write(self, stream: dict[str, str], t_ns: int, data: bytes) -> None:
        """Write one message of ``stream`` (topic, type, format, qos, msgdef, digest)."""
        from rosbags.rosbag2.metadata import parse_qos

        key = (stream["topic"], stream["type"], stream["qos"])
        if key not in self.conns:
            msgdef, digest = stream["msgdef"], stream["digest"]
            if not msgdef and stream["type"] in self.store.fielddefs:
                msgdef = self.store.generate_msgdef(stream["type"], ros_version=2)[0]
                digest = digest or self.store.hash_rihs01(stream["type"])
            try:
                qos = list(parse_qos(stream["qos"])) if stream["qos"] else []
            except Exception as err:  # damaged QoS text: the topic keeps the default QoS
                self.damage.append(f"QoS of {stream['topic']} cannot be read ({err}); left empty")
                qos = []
            self.conns[key] = self.writer.add_connection(
                stream["topic"],
                stream["type"],
                msgdef=msgdef,
                rihs01=digest or "RIHS01_" + "0" * 64,
                serialization_format=stream["format"] or "cdr",
                offered_qos_profiles=qos,
            )
            self.tally.stream(key, stream["topic"], stream["type"])
        self.writer.write(self.conns[key], int(t_ns), data)
        self.tally.keep(key)


def _from_mcap(path: Path, buf: Any, out: _Rosbag2Out) -> bool:
    """Copy the messages of one .mcap storage file; return whether more may be lost."""
    from afford_logs.io.recover_mcap import BadRecord, Channel, McapScan, Schema, scan_mcap

    scan = McapScan()
    try:
        for item in scan_mcap(buf, scan):
            if isinstance(item, Schema | Channel):
                continue
            channel = scan.channels.get(item.channel_id)
            if channel is None:
                out.tally.unattributed += 1
                continue
            schema = scan.schemas.get(channel.schema_id)
            stream = {
                "topic": channel.topic,
                "type": schema.name if schema else "",
                "format": channel.message_encoding,
                "qos": channel.metadata.get("offered_qos_profiles", ""),
                "msgdef": schema.data.decode(errors="replace") if schema else "",
                "digest": "",
            }
            out.write(stream, item.log_time, item.data)
    except BadRecord as err:
        raise _nothing(path, "it is not an MCAP file", err) from err
    out.damage.extend(f"{path.name}: {d}" for d in scan.damage)
    return scan.unknown_loss


def _from_db3(path: Path, buf: Any, out: _Rosbag2Out) -> None:
    """Copy the messages of one .db3 storage file."""
    tables, rows = _db3_messages(path, buf, out.damage)
    topics = {t.get("id"): t for t in tables.get("topics", [])}
    defs = {d.get("topic_type"): d for d in tables.get("message_definitions", [])}
    for _, topic_id, timestamp, data in rows:
        t = topics.get(topic_id)
        if t is None or not t.get("name") or not t.get("type"):
            out.tally.unattributed += 1
            continue
        d = defs.get(t["type"], {})
        stream = {
            "topic": str(t["name"]),
            "type": str(t["type"]),
            "format": str(t.get("serialization_format") or "cdr"),
            "qos": str(t.get("offered_qos_profiles") or ""),
            "msgdef": str(d.get("encoded_message_definition") or ""),
            "digest": str(t.get("type_description_hash") or d.get("type_description_hash") or ""),
        }
        out.write(stream, timestamp, bytes(data))


def recover_rosbag2(src: Path, dst: Path, *, force: bool) -> RecoverSummary:
    """A rosbag2 folder or ``.db3``: its storage files read again, a new rosbag2 written.

    A folder gives a folder (``<dst>/<dst name>.db3`` or ``.mcap`` and a new metadata.yaml),
    a ``.db3`` a ``.db3``.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    files = _storage_files(src)
    mcap_storage = all(f.suffix == ".mcap" for f in files)
    tally, damage = _Tally(), []
    unknown = False
    with atomic_output(dst, force=force, inputs=[src]) as tmp:
        # rosbags names the storage file after its folder: write the bag as <holder>/<name>
        holder = tmp if src.is_dir() else tmp.with_name(f"{tmp.name[:-8]}.bag.partial")
        holder.mkdir()
        folder = holder / dst.name
        try:
            plugin = StoragePlugin.MCAP if mcap_storage else StoragePlugin.SQLITE3
            with Writer(folder, version=8, storage_plugin=plugin) as writer:
                out = _Rosbag2Out(writer, tally, damage)
                for path in files:
                    with _mapped(path) as buf:
                        if path.suffix == ".mcap":
                            unknown |= _from_mcap(path, buf, out)
                        else:
                            _from_db3(path, buf, out)
            if src.is_dir():
                for part in folder.iterdir():
                    part.rename(tmp / part.name)
                folder.rmdir()
            else:
                next(folder.glob(f"*{src.suffix}")).rename(tmp)
        finally:
            if holder != tmp:
                shutil.rmtree(holder, ignore_errors=True)
    listed = _listed_counts(src)
    rows = tally.rows(None, {})
    if listed is not None:
        for row in rows:
            row.lost = max(0, listed.get(row.topic, row.kept) - row.kept)
    return RecoverSummary(
        src=src,
        dst=dst,
        container=f"rosbag2 ({'mcap' if mcap_storage else 'sqlite3'})",
        topics=rows,
        damage=damage,
        unattributed=tally.unattributed,
        unknown_loss=unknown or (bool(damage) and listed is None),
    )


def _listed_counts(src: Path) -> dict[str, int] | None:
    """Per-topic counts of the folder's metadata.yaml (even a stale one), if readable."""
    meta = src / "metadata.yaml" if src.is_dir() else None
    if meta is None or not meta.is_file():
        return None
    try:
        from ruamel.yaml import YAML

        info = YAML(typ="safe").load(meta.read_text())["rosbag2_bagfile_information"]
        return {
            t["topic_metadata"]["name"]: int(t["message_count"])
            for t in info["topics_with_message_count"]
        }
    except Exception:  # unreadable metadata: no counts to compare with
        return None
