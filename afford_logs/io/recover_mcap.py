"""Scan a damaged MCAP file record by record, the way ``mcap recover`` does.

An MCAP is a magic, then records ``<opcode u8><length u64><content>``: the data section
(schemas, channels, messages, chunks of them, metadata, attachments), then a summary section
and a footer that readers start from. A recording that stopped without ``finish()`` has no
summary or footer; a cut copy ends inside a record; flipped bits break a chunk's compression or
CRC. Here the data section is walked from the start: every chunk that decompresses and
matches its CRC gives all its records, an uncompressed chunk that was cut gives the records
before the cut, a damaged chunk is skipped (its message indexes, when they survived, say how
many messages it held) and the walk goes on with the next record. Every length is checked
against the bytes that are there before anything is allocated.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from isal.isal_zlib import crc32

from afford_logs.io.recover import note_garbage

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_ATTACHMENT, OP_STATISTICS, OP_METADATA, OP_DATA_END = 7, 9, 11, 12, 15
_KNOWN_OPS = frozenset(range(1, 16))


class BadRecord(Exception):
    """Bytes that are not a record (internal to the scan)."""


@dataclass(frozen=True)
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class Message:
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


@dataclass
class McapScan:
    """What the scan found besides the messages (see :func:`scan_mcap`)."""

    profile: str = ""
    library: str = ""
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    #: channel -> messages the file's summary lists (None: no intact summary)
    expected: dict[int, int] | None = None
    #: channel -> messages of skipped chunks, from the message indexes after them
    lost_in_chunks: dict[int, int] = field(default_factory=dict)
    unknown_loss: bool = False
    damage: list[str] = field(default_factory=list)
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    attachments: list[tuple[int, int, str, str, bytes]] = field(default_factory=list)


class _Reader:
    """Little-endian fields out of one record's content, never past its end."""

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.pos = 0

    def take(self, n: int) -> bytes:
        if n < 0 or n > len(self.data) - self.pos:
            raise BadRecord(f"a field of {n} bytes runs past its record")
        out = self.data[self.pos : self.pos + n]
        self.pos += n
        return out

    def u16(self) -> int:
        return int(struct.unpack("<H", self.take(2))[0])

    def u32(self) -> int:
        return int(struct.unpack("<I", self.take(4))[0])

    def u64(self) -> int:
        return int(struct.unpack("<Q", self.take(8))[0])

    def text(self) -> str:
        try:
            return self.take(self.u32()).decode()
        except UnicodeDecodeError:
            raise BadRecord("a string that is not UTF-8") from None

    def string_map(self) -> dict[str, str]:
        body = _Reader(self.take(self.u32()))
        out = {}
        while body.pos < len(body.data):
            key = body.text()
            out[key] = body.text()
        return out


def _schema(r: _Reader) -> Schema:
    return Schema(r.u16(), r.text(), r.text(), r.take(r.u32()))


def _channel(r: _Reader) -> Channel:
    return Channel(r.u16(), r.u16(), r.text(), r.text(), r.string_map())


def _message(r: _Reader) -> Message:
    return Message(r.u16(), r.u32(), r.u64(), r.u64(), r.data[r.pos :])


def _records(buf: Any, pos: int, end: int) -> Iterator[tuple[int, int, int, int]]:
    """Yield (opcode, record start, content start, content end) of the records in buf[pos:end].

    The last one's content end may lie past ``end`` (a cut record); after it nothing follows.

    Raises:
        BadRecord: bytes at a record start that are not a record.
    """
    while pos < end:
        if pos + 9 > end:
            yield -1, pos, pos, pos + 9  # cut inside a record's opcode and length
            return
        op = buf[pos]
        length = int(struct.unpack_from("<Q", buf, pos + 1)[0])
        if op not in _KNOWN_OPS and op < 0x80:
            raise BadRecord(f"opcode {op:#x} at byte {pos}")
        if length > 1 << 40:
            raise BadRecord(f"a record of {length} bytes at byte {pos}")
        yield op, pos, pos + 9, pos + 9 + length
        pos += 9 + length


def _chunk_data(content: bytes, complete: bool) -> tuple[bytes, bool]:
    """The records of a chunk record's content; whether all of them are there (CRC checked)."""
    r = _Reader(content)
    r.u64(), r.u64()  # message start and end time
    size, crc = r.u64(), r.u32()
    compression = r.text()
    n = r.u64()
    records = r.data[r.pos : r.pos + n]
    whole = complete and len(records) == n
    if compression == "":
        data = records
    elif not whole:
        raise BadRecord(f"the chunk is cut and {compression}-compressed")
    elif compression == "lz4":
        import lz4.frame

        data = bytes(lz4.frame.decompress(records))
    elif compression == "zstd":
        import zstandard

        if size > 1 << 34:
            raise BadRecord(f"an uncompressed size of {size} bytes")
        data = zstandard.ZstdDecompressor().decompress(records, max_output_size=size)
    else:
        raise BadRecord(f"chunk compression {compression!r}")
    if whole:
        if len(data) != size:
            raise BadRecord(f"it decompresses to {len(data)} bytes, not {size}")
        if crc and crc32(data) != crc:
            raise BadRecord("its CRC does not match")
    return data, whole


def _read_summary(buf: Any, size: int, scan: McapScan) -> None:
    """Schemas, channels and message counts from an intact summary section, if there is one."""
    if size < 8 + 9 + 20 + 8 or bytes(buf[size - 8 :]) != MAGIC:
        return
    footer = size - 8 - 29
    if buf[footer] != OP_FOOTER:
        return
    start = int(struct.unpack_from("<Q", buf, footer + 9)[0])
    if not 8 < start < footer:
        return
    found = McapScan(expected={})
    try:
        for op, _, cstart, cend in _records(buf, start, footer):
            if cend > footer:
                return
            r = _Reader(bytes(buf[cstart:cend]))
            if op == OP_SCHEMA:
                s = _schema(r)
                found.schemas[s.id] = s
            elif op == OP_CHANNEL:
                c = _channel(r)
                found.channels[c.id] = c
            elif op == OP_STATISTICS:
                r.take(8 + 2 + 4 + 4 + 4 + 4 + 8 + 8)
                body = _Reader(r.take(r.u32()))
                assert found.expected is not None
                while body.pos < len(body.data):
                    channel = body.u16()
                    found.expected[channel] = body.u64()
    except (BadRecord, struct.error):
        return
    scan.schemas.update(found.schemas)
    scan.channels.update(found.channels)
    scan.expected = found.expected


def _next_record(buf: Any, pos: int, size: int) -> int | None:
    """The start of the next chunk record after damage at ``pos`` (one whose header parses)."""
    at = pos
    while True:
        at = buf.find(bytes([OP_CHUNK]), at, size)
        if at < 0 or at + 9 + 37 > size:
            return None
        length = int(struct.unpack_from("<Q", buf, at + 1)[0])
        if 37 <= length <= size - at - 9:
            try:
                r = _Reader(bytes(buf[at + 9 : at + 9 + min(length, 1024)]))
                start, end, _, _ = r.u64(), r.u64(), r.u64(), r.u32()
                compression = r.text()
                if start <= end and compression in ("", "lz4", "zstd"):
                    return at
            except (BadRecord, struct.error):
                pass
        at += 1


def scan_mcap(buf: Any, scan: McapScan) -> Iterator[Schema | Channel | Message]:
    """Yield the channels (each after its schema) and messages of the MCAP in ``buf``.

    ``buf`` is bytes or an mmap. In file order; a channel comes before the first message that
    uses it. The header, metadata and attachments go into ``scan``, with the counts the
    file's own summary or message indexes list (for the messages lost) and the damage found.

    Raises:
        BadRecord: ``buf`` does not start like an MCAP.
    """
    size = len(buf)
    if bytes(buf[:8]) != MAGIC:
        raise BadRecord("it does not start with the MCAP magic")
    _read_summary(buf, size, scan)
    announced: set[tuple[str, int]] = set()
    state = {"chunk_lost": False}
    pos = 8
    while pos < size:
        try:
            for op, start, cstart, cend in _records(buf, pos, size):
                pos = min(cend, size)
                if (op, cend - cstart) in ((OP_DATA_END, 4), (OP_FOOTER, 20)):
                    return  # the summary section follows: its records are not data
                if op == OP_CHUNK:
                    yield from _chunk(buf, start, cstart, cend, scan, announced, state)
                    if cend > size:
                        return
                    continue
                if cend > size:
                    scan.damage.append(f"the file ends inside the record at byte {start}")
                    scan.unknown_loss |= op != OP_MESSAGE_INDEX
                    return
                try:
                    yield from _record(op, bytes(buf[cstart:cend]), scan, announced, state)
                except (BadRecord, struct.error) as err:
                    scan.damage.append(f"record at byte {start} is skipped: {err}")
                    scan.unknown_loss |= op == OP_MESSAGE
            return
        except (BadRecord, struct.error) as err:
            nxt = note_garbage(scan, pos, _next_record(buf, pos + 1, size), size, err)
            if nxt is None:
                return
            pos = nxt


def _chunk(
    buf: Any,
    start: int,
    cstart: int,
    cend: int,
    scan: McapScan,
    announced: set[tuple[str, int]],
    state: dict[str, bool],
) -> Iterator[Schema | Channel | Message]:
    """The records of one chunk record: all, those before a cut, or none when damaged."""
    size = len(buf)
    try:
        data, whole = _chunk_data(bytes(buf[cstart : min(cend, size)]), cend <= size)
        inner = list(_inner(data, whole))
        state["chunk_lost"] = False
    except (BadRecord, struct.error, RuntimeError, ValueError, MemoryError) as err:
        scan.damage.append(f"chunk at byte {start} is skipped: {err}")
        state["chunk_lost"] = True  # the message indexes after it say what it held
        inner = []
    for item in inner:
        yield from _announce(item, scan, announced)
    if cend > size:
        scan.damage.append(f"the file ends inside the chunk at byte {start}")
        scan.unknown_loss = True


def _record(
    op: int,
    content: bytes,
    scan: McapScan,
    announced: set[tuple[str, int]],
    state: dict[str, bool],
) -> Iterator[Schema | Channel | Message]:
    """One record of the data section outside chunks."""
    r = _Reader(content)
    if op == OP_HEADER:
        scan.profile, scan.library = r.text(), r.text()
    elif op == OP_SCHEMA:
        yield from _announce(_schema(r), scan, announced)
    elif op == OP_CHANNEL:
        yield from _announce(_channel(r), scan, announced)
    elif op == OP_MESSAGE:
        yield from _announce(_message(r), scan, announced)
    elif op == OP_MESSAGE_INDEX and state["chunk_lost"]:
        channel = r.u16()
        entries = r.u32() // 16
        scan.lost_in_chunks[channel] = scan.lost_in_chunks.get(channel, 0) + entries
    elif op == OP_METADATA:
        scan.metadata.append((r.text(), r.string_map()))
    elif op == OP_ATTACHMENT:
        log_time, create_time = r.u64(), r.u64()
        name, media = r.text(), r.text()
        scan.attachments.append((log_time, create_time, name, media, r.take(r.u64())))


def _inner(data: bytes, whole: bool) -> Iterator[Schema | Channel | Message]:
    """The schema, channel and message records in a chunk's (possibly cut) records."""
    for op, _, cstart, cend in _records(data, 0, len(data)):
        if cend > len(data):
            if whole:
                raise BadRecord("a record runs past the end of its chunk")
            return
        r = _Reader(data[cstart:cend])
        if op == OP_SCHEMA:
            yield _schema(r)
        elif op == OP_CHANNEL:
            yield _channel(r)
        elif op == OP_MESSAGE:
            yield _message(r)


def _announce(
    item: Schema | Channel | Message, scan: McapScan, announced: set[tuple[str, int]]
) -> Iterator[Schema | Channel | Message]:
    """Yield channels (after their schema) once each, and messages after their channel.

    The first definition of an id wins (a later, damaged copy does not replace it); a
    message whose channel is unknown is yielded all the same, for the caller to count lost.
    """
    if isinstance(item, Schema):
        scan.schemas.setdefault(item.id, item)
        return
    channel_id = item.id if isinstance(item, Channel) else item.channel_id
    if isinstance(item, Channel):
        scan.channels.setdefault(item.id, item)
    channel = scan.channels.get(channel_id)
    if channel is not None and ("channel", channel.id) not in announced:
        schema = scan.schemas.get(channel.schema_id)
        if schema is not None and ("schema", schema.id) not in announced:
            announced.add(("schema", schema.id))
            yield schema
        announced.add(("channel", channel.id))
        yield channel
    if isinstance(item, Message):
        yield item
