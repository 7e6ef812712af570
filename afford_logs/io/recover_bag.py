"""Scan a damaged ROS 1 bag record by record, the way ``rosbag reindex`` does.

A bag is ``#ROSBAG V2.0`` then records: ``<header length><header fields><data length><data>``,
each header field ``<length>name=value``, the ``op`` field saying what the record is. The
messages live in chunk records (compressed or not) next to the connection records that name
their topics; index records after each chunk count its messages per connection, and the
index at the end (connections, chunk infos) is what a reader needs to open the file. A
recording stopped by a crash has no end index (and may have a last chunk whose lengths were
never filled in); a cut copy ends in the middle of a record. Here the file is walked from the
start: every complete message of a readable chunk is yielded, a cut chunk gives what it holds
up to the cut, and after damage the scan looks for the next chunk header and goes on. Every
length is checked against the bytes that are there before anything is allocated.
"""

from __future__ import annotations

import bz2
import re
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

from afford_logs.io.recover import note_garbage

MAGIC = b"#ROSBAG V2.0\n"
OP_MSGDATA, OP_BAGHEADER, OP_IDXDATA, OP_CHUNK, OP_CHUNK_INFO, OP_CONNECTION = 2, 3, 4, 5, 6, 7
_U32 = struct.Struct("<I")
_OP_FIELD = re.compile(rb"\x04\x00\x00\x00op=")


class BadRecord(Exception):
    """Bytes that are not a record (internal to the scan)."""


class CutRecord(BadRecord):
    """A record that runs past the end of the bytes there are."""


@dataclass(frozen=True)
class BagConnection:
    """One connection of a bag, from its connection record."""

    conn: int
    topic: str
    msgtype: str  # ROS 2 spelling, as rosbags uses it: sensor_msgs/msg/Image
    msgdef: str
    md5sum: str
    callerid: str | None
    latching: int | None


@dataclass
class BagScan:
    """What the scan found besides the messages: connections, counts, damage, compression."""

    connections: dict[int, BagConnection] = field(default_factory=dict)
    expected: dict[int, int] = field(default_factory=dict)  # conn -> messages the index lists
    unknown_loss: bool = False  # damage whose message count no index tells
    damage: list[str] = field(default_factory=list)
    compression: str = "none"


def _u32(buf: Any, pos: int) -> int:
    return int(_U32.unpack_from(buf, pos)[0])


def _fields(buf: Any, start: int, end: int) -> dict[str, bytes]:
    out: dict[str, bytes] = {}
    pos = start
    while pos < end:
        if pos + 4 > end:
            raise BadRecord("a header field length runs past its header")
        n = _u32(buf, pos)
        pos += 4
        if n > end - pos:
            raise BadRecord("a header field runs past its header")
        name, sep, value = bytes(buf[pos : pos + n]).partition(b"=")
        if not sep or not name:
            raise BadRecord("a header field without name=value")
        try:
            out[name.decode("ascii")] = value
        except UnicodeDecodeError:
            raise BadRecord("a header field name that is not text") from None
        pos += n
    return out


def read_record(buf: Any, pos: int, limit: int) -> tuple[dict[str, bytes], int, int]:
    """Parse the record at ``pos``; return (header fields, data start, data end).

    The data end may lie past ``limit`` (a cut record): only the header must be complete.

    Raises:
        CutRecord: the header itself is cut. BadRecord: not a record.
    """
    if pos + 4 > limit:
        raise CutRecord("the file ends inside a record header")
    hlen = _u32(buf, pos)
    if hlen < 5 or hlen > 1 << 24:
        raise BadRecord(f"a header length of {hlen} bytes")
    if pos + 8 + hlen > limit:
        raise CutRecord("the file ends inside a record header")
    fields = _fields(buf, pos + 4, pos + 4 + hlen)
    op = fields.get("op", b"")
    if len(op) != 1 or op[0] not in (2, 3, 4, 5, 6, 7):
        raise BadRecord(f"a record with op {op!r}")
    dstart = pos + 8 + hlen
    return fields, dstart, dstart + _u32(buf, pos + 4 + hlen)


def _time_ns(value: bytes) -> int:
    if len(value) != 8:
        raise BadRecord("a time field that is not 8 bytes")
    sec, nsec = struct.unpack("<II", value)
    return sec * 1_000_000_000 + nsec


def _int_field(fields: dict[str, bytes], name: str) -> int:
    value = fields.get(name, b"")
    if len(value) != 4:
        raise BadRecord(f"field {name} is not 4 bytes")
    return _u32(value, 0)


def _connection(fields: dict[str, bytes], buf: Any, dstart: int, dend: int) -> BagConnection:
    conn = _int_field(fields, "conn")
    info = _fields(buf, dstart, dend)
    try:
        topic = (fields.get("topic") or info.get("topic", b"")).decode()
        msgtype = info["type"].decode()
        msgdef = info.get("message_definition", b"").decode()
        md5 = info.get("md5sum", b"").decode()
        callerid = info["callerid"].decode() if "callerid" in info else None
        latching = int(info["latching"].decode()) if "latching" in info else None
    except (KeyError, UnicodeDecodeError, ValueError) as err:
        raise BadRecord(f"a connection record without {err}") from None
    if not topic or "/" not in msgtype:
        raise BadRecord("a connection record without topic or type")
    pkg, _, name = msgtype.partition("/")
    return BagConnection(conn, topic, f"{pkg}/msg/{name}", msgdef, md5, callerid, latching)


def _decompress(kind: str, raw: bytes, complete: bool) -> bytes:
    """Decompress chunk data; a cut chunk gives what its complete blocks hold."""
    if kind == "none":
        return raw
    if kind == "bz2":
        return bz2.BZ2Decompressor().decompress(raw)
    if kind == "lz4":
        import lz4.frame

        if complete:
            return bytes(lz4.frame.decompress(raw))
        return bytes(lz4.frame.LZ4FrameDecompressor().decompress(raw))
    raise BadRecord(f"chunk compression {kind!r}")


Message = tuple[int, int, bytes]  # (conn, time ns, serialised message)


def _chunk_records(
    data: bytes, scan: BagScan, on_connection: Callable[[BagConnection], None]
) -> Iterator[Message]:
    """The connection and message records of one chunk's data, up to its end or damage."""
    pos = 0
    while pos < len(data):
        try:
            fields, dstart, dend = read_record(data, pos, len(data))
        except CutRecord:
            return
        if dend > len(data):
            return  # the last record is cut: the messages before it are complete
        op = fields["op"][0]
        if op == OP_CONNECTION:
            conn = _connection(fields, data, dstart, dend)
            if conn.conn not in scan.connections:
                scan.connections[conn.conn] = conn
                on_connection(conn)
        elif op == OP_MSGDATA:
            yield _int_field(fields, "conn"), _time_ns(fields.get("time", b"")), data[dstart:dend]
        pos = dend


def _read_index(buf: Any, pos: int, size: int) -> tuple[list[BagConnection], dict[int, int]]:
    """Connections and message counts of the index at the end; empty unless all of it parses."""
    conns: list[BagConnection] = []
    counts: dict[int, int] = {}
    try:
        while pos < size:
            fields, dstart, dend = read_record(buf, pos, size)
            if dend > size:
                raise BadRecord("cut")
            op = fields["op"][0]
            if op == OP_CONNECTION:
                conns.append(_connection(fields, buf, dstart, dend))
            elif op == OP_CHUNK_INFO:
                body = bytes(buf[dstart:dend])
                for k in range(0, len(body) - 7, 8):
                    cid, count = struct.unpack_from("<II", body, k)
                    counts[cid] = counts.get(cid, 0) + count
            else:
                raise BadRecord("not an index record")
            pos = dend
    except BadRecord:
        return [], {}
    return conns, counts


def _index_counts(buf: Any, pos: int, size: int) -> tuple[dict[int, int], int]:
    """The index-data records after a chunk: conn -> messages, and where they end."""
    counts: dict[int, int] = {}
    while pos < size:
        try:
            fields, dstart, dend = read_record(buf, pos, size)
        except BadRecord:
            break
        if fields["op"][0] != OP_IDXDATA or dend > size:
            break
        try:
            counts[_int_field(fields, "conn")] = _int_field(fields, "count")
        except BadRecord:
            break
        pos = dend
    return counts, pos


def _next_chunk(buf: Any, pos: int, size: int) -> int | None:
    """The start of the next record after ``pos`` that parses as a chunk header, if any."""
    for found in _OP_FIELD.finditer(buf, pos):
        # the op field is one of the first header fields: try the starts just before it
        for start in range(max(pos, found.start() - 64), found.start() - 3):
            try:
                fields, _, _ = read_record(buf, start, size)
            except BadRecord:
                continue
            if fields["op"][0] == OP_CHUNK and "compression" in fields:
                return start
    return None


def scan_bag(
    buf: Any, scan: BagScan, on_connection: Callable[[BagConnection], None]
) -> Iterator[Message]:
    """Yield every complete message of the bag in ``buf`` (bytes or an mmap), in file order.

    ``on_connection`` is called for each connection before its first message; ``scan``
    collects the connections, the counts the bag's own index lists (for messages lost),
    the damage found and the chunks' compression.

    Raises:
        BadRecord: ``buf`` does not start like a ROS 1 bag, or has no bag header.
    """
    size = len(buf)
    if bytes(buf[: len(MAGIC)]) != MAGIC:
        raise BadRecord("it does not start with #ROSBAG V2.0")
    fields, _, pos = read_record(buf, len(MAGIC), size)
    if fields["op"][0] != OP_BAGHEADER:
        raise BadRecord("its first record is not the bag header")
    index_pos = struct.unpack("<Q", fields.get("index_pos", bytes(8)).ljust(8, b"\0")[:8])[0]
    conns, expected = _read_index(buf, index_pos, size) if 0 < index_pos < size else ([], {})
    indexed = bool(conns)  # the bag's own index is whole: its counts are the truth
    for conn in conns:
        if conn.conn not in scan.connections:
            scan.connections[conn.conn] = conn
            on_connection(conn)
    scan.expected.update(expected)
    compression_seen = False
    while pos < size:
        try:
            fields, dstart, dend = read_record(buf, pos, size)
        except CutRecord:
            scan.damage.append(f"the file ends inside the record at byte {pos}")
            scan.unknown_loss = True
            break
        except BadRecord as err:
            nxt = note_garbage(scan, pos, _next_chunk(buf, pos + 1, size), size, err)
            if nxt is None:
                break
            pos = nxt
            continue
        op = fields["op"][0]
        if op == OP_CHUNK:
            kind = fields.get("compression", b"?").decode("ascii", "replace")
            if not compression_seen:
                scan.compression, compression_seen = kind, True
            cut = dend > size or dend == dstart  # data past the end, or never filled in
            raw = bytes(buf[dstart : min(dend, size) if dend > dstart else size])
            counts, after = _index_counts(buf, dend, size) if not cut else ({}, size)
            try:
                data = _decompress(kind, raw, complete=not cut)
                yield from _chunk_records(data, scan, on_connection)
            except (BadRecord, OSError, ValueError, RuntimeError, EOFError) as err:
                scan.damage.append(f"chunk at byte {pos} is damaged ({err})")
                scan.unknown_loss |= not counts
            if cut:
                scan.damage.append(f"the file ends inside the chunk at byte {pos}")
                scan.unknown_loss = True
                break
            if not indexed:
                for cid, count in counts.items():
                    scan.expected[cid] = scan.expected.get(cid, 0) + count
            pos = after
            continue
        if dend > size:
            scan.damage.append(f"the file ends inside the record at byte {pos}")
            break
        if op == OP_CONNECTION:
            try:
                conn = _connection(fields, buf, dstart, dend)
            except BadRecord as err:
                scan.damage.append(f"connection record at byte {pos} is damaged ({err})")
            else:
                if conn.conn not in scan.connections:
                    scan.connections[conn.conn] = conn
                    on_connection(conn)
        elif op == OP_MSGDATA:  # a message outside any chunk (not written by rosbag)
            try:
                yield (
                    _int_field(fields, "conn"),
                    _time_ns(fields.get("time", b"")),
                    bytes(buf[dstart:dend]),
                )
            except BadRecord as err:
                scan.damage.append(f"message record at byte {pos} is damaged ({err})")
        pos = dend
