"""An MCAP writer that compresses its chunks on worker threads, byte for byte mcap's own.

mcap's ``Writer`` compresses each chunk, computes its CRC and writes it on the caller's thread,
which in ``convert`` (a 5 MB point cloud per frame) is most of the run. :class:`ChunkedWriter`
lays out the file exactly as ``mcap.writer.Writer`` with its defaults does (same chunking rule,
records, indexes, summary, CRCs), but hands each full chunk to a pool: compression and CRC run
on ``workers`` threads (lz4, zstandard and ISA-L's CRC release the GIL), and one more thread
writes the finished chunks to the stream in order. The bytes do not depend on ``workers`` (a
test compares them with mcap's ``Writer``); at most ``2 * workers + 2`` chunks are in flight.

A chunk is held as a list of buffers, not one: a message's data of :data:`BY_REFERENCE` bytes
or more is kept as the caller passed it, between the packed small records, and lz4 and the
CRC run over the pieces in turn (lz4's streaming frame gives the bytes of its one-shot call).
mcap's ``ChunkBuilder`` copied every point cloud into the chunk first.
"""

from __future__ import annotations

import struct
from collections import OrderedDict, defaultdict, deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from enum import Enum
from typing import IO

from isal.isal_zlib import crc32  # zlib's CRC-32, 3-4x faster (PCLMUL)
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC

CHUNK_SIZE = 1024 * 1024  # mcap's default: a chunk ends once it holds more than this
BY_REFERENCE = 64 * 1024  # message data this large joins a chunk as it is, not copied

Buffer = bytes | bytearray | memoryview
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, times


class Compression(Enum):
    """Compression of the MCAP chunks (``--compression``): the value is the CLI's spelling."""

    LZ4 = "lz4"
    ZSTD = "zstd"
    NONE = "none"

    @property
    def record_name(self) -> str:
        """The chunk record's ``compression`` field ("" for none)."""
        return "" if self is Compression.NONE else self.value


def _compressor(compression: Compression) -> Callable[[list[Buffer], int], list[Buffer]]:
    """The chunk compression: (the chunk's pieces, their total size) -> the compressed pieces."""
    if compression is Compression.LZ4:
        import lz4.frame

        def lz4_frame(parts: list[Buffer], size: int) -> list[Buffer]:
            # the frame lz4.frame.compress(b"".join(parts)) writes, without the join
            compressor = lz4.frame.LZ4FrameCompressor()
            out: list[Buffer] = [compressor.begin(size)]
            for part in parts:
                piece = compressor.compress(part)
                if piece:
                    out.append(piece)
            out.append(compressor.flush())
            return out

        return lz4_frame
    if compression is Compression.ZSTD:
        import zstandard

        return lambda parts, _: [zstandard.compress(b"".join(parts))]
    return lambda parts, _: parts


class _ChunkRecords:
    """The records of the chunk being built, as mcap's ``ChunkBuilder`` lays them out.

    Schemas, channels, message headers and small message data are packed into a bytearray;
    data of :data:`BY_REFERENCE` bytes or more is kept as passed, so the writer holds a
    reference to it until its chunk is written (the caller must not change it).
    """

    def __init__(self) -> None:
        self.parts: list[Buffer] = []
        self._tail = bytearray()
        self.count = 0  # bytes of records
        self.num_messages = 0
        self.message_start_time = 0
        self.message_end_time = 0
        self.message_indices: dict[int, MessageIndex] = {}

    def add_record(self, record: Schema | Channel) -> None:
        rb = RecordBuilder()
        record.write(rb)
        data = rb.end()
        self._tail += data
        self.count += len(data)

    def add_message(
        self, channel_id: int, log_time: int, data: Buffer, publish_time: int, sequence: int
    ) -> None:
        if self.num_messages == 0:
            self.message_start_time = log_time
        else:
            self.message_start_time = min(self.message_start_time, log_time)
        self.message_end_time = max(self.message_end_time, log_time)
        index = self.message_indices.get(channel_id)
        if index is None:
            index = self.message_indices[channel_id] = MessageIndex(
                channel_id=channel_id, records=[]
            )
        index.records.append((log_time, self.count))
        self.num_messages += 1
        if isinstance(data, memoryview):
            data = data.cast("B")
        size = len(data)
        self._tail += _MESSAGE_HEAD.pack(
            Opcode.MESSAGE, 22 + size, channel_id, sequence, log_time, publish_time
        )
        if size >= BY_REFERENCE:
            self.parts += (self._tail, data)
            self._tail = bytearray()
        else:
            self._tail += data
        self.count += _MESSAGE_HEAD.size + size

    def end(self) -> list[Buffer]:
        """The chunk's pieces, in order."""
        return self.parts + [self._tail] if self._tail else list(self.parts)


class _PendingChunk:
    """A full chunk on its way to the stream: its records, indexes and the compression job."""

    def __init__(
        self,
        records: _ChunkRecords,
        packed: Future[tuple[list[Buffer], int]] | tuple[list[Buffer], int],
    ) -> None:
        self.start_time = records.message_start_time
        self.end_time = records.message_end_time
        self.indices: dict[int, MessageIndex] = records.message_indices
        self.uncompressed_size = records.count
        self.packed = packed


class ChunkedWriter:
    """MCAP writing as ``mcap.writer.Writer(stream, compression=...)``, chunks compressed on threads.

    The calls are the same: ``start``, ``register_schema``, ``register_channel``,
    ``add_message``, ``add_metadata``, ``finish``. ``workers`` 0 compresses on the calling
    thread. ``close`` (also on an error) stops the threads without finishing the file.
    """

    def __init__(
        self, stream: IO[bytes], *, compression: Compression = Compression.LZ4, workers: int = 0
    ) -> None:
        self._stream = stream
        self._compression = compression
        self._compress = _compressor(compression)
        self._builder = _ChunkRecords()
        self._schemas: OrderedDict[int, Schema] = OrderedDict()
        self._channels: OrderedDict[int, Channel] = OrderedDict()
        self._chunk_indices: list[ChunkIndex] = []
        self._metadata_indices: list[MetadataIndex] = []
        self._stats = Statistics(
            attachment_count=0,
            channel_count=0,
            channel_message_counts=defaultdict(int),
            chunk_count=0,
            message_count=0,
            metadata_count=0,
            message_start_time=0,
            message_end_time=0,
            schema_count=0,
        )
        self._pool = ThreadPoolExecutor(workers, "afford-mcap-pack") if workers > 0 else None
        # one thread writes, in submission order: the stream sees the records in file order
        self._io = ThreadPoolExecutor(1, "afford-mcap-write") if workers > 0 else None
        self._in_flight: deque[Future[None]] = deque()
        self._max_in_flight = 2 * workers + 2
        self._pos = 0  # bytes handed to the stream so far (the writer thread's position)

    # -- the stream, in order ------------------------------------------------------------

    def _emit(self, job: Callable[[], None]) -> None:
        """Run ``job`` (which writes to the stream) after every job emitted before it."""
        if self._io is None:
            job()
            return
        self._in_flight.append(self._io.submit(job))
        while len(self._in_flight) > self._max_in_flight:
            self._in_flight.popleft().result()
        while self._in_flight and self._in_flight[0].done():
            self._in_flight.popleft().result()  # raises a failed job's error here

    def _drain(self) -> None:
        while self._in_flight:
            self._in_flight.popleft().result()

    def _write(self, data: Buffer) -> None:
        self._stream.write(data)
        self._pos += len(data)

    def _write_records(self, build: Callable[[RecordBuilder], None]) -> None:
        rb = RecordBuilder()
        build(rb)
        data = rb.end()
        self._emit(lambda: self._write(data))

    # -- the records ---------------------------------------------------------------------

    def start(self, profile: str = "", library: str = "") -> None:
        header = Header(profile, library)
        self._emit(lambda: self._write(MCAP0_MAGIC))
        self._write_records(header.write)

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema_id = len(self._schemas) + 1
        schema = Schema(id=schema_id, data=data, encoding=encoding, name=name)
        self._schemas[schema_id] = schema
        self._stats.schema_count += 1
        self._builder.add_record(schema)
        self._maybe_end_chunk()
        return schema_id

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]
    ) -> int:
        channel_id = len(self._channels) + 1
        channel = Channel(
            id=channel_id,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=metadata,
        )
        self._channels[channel_id] = channel
        self._stats.channel_count += 1
        self._builder.add_record(channel)
        self._maybe_end_chunk()
        return channel_id

    def add_message(
        self, channel_id: int, log_time: int, data: Buffer, publish_time: int, sequence: int = 0
    ) -> None:
        """Add a message; ``data`` of :data:`BY_REFERENCE` bytes or more is kept by reference
        until its chunk is written: do not change it after the call."""
        stats = self._stats
        if stats.message_count == 0:
            stats.message_start_time = log_time
        else:
            stats.message_start_time = min(log_time, stats.message_start_time)
        stats.message_end_time = max(log_time, stats.message_end_time)
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1
        self._builder.add_message(channel_id, log_time, data, publish_time, sequence)
        self._maybe_end_chunk()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._stats.metadata_count += 1
        record = Metadata(name=name, metadata=data)

        def job() -> None:
            rb = RecordBuilder()
            record.write(rb)
            self._metadata_indices.append(
                MetadataIndex(offset=self._pos, length=rb.count, name=name)
            )
            self._write(rb.end())

        self._emit(job)

    # -- chunks --------------------------------------------------------------------------

    def _maybe_end_chunk(self) -> None:
        if self._builder.count > CHUNK_SIZE:
            self._end_chunk()

    def _pack(self, parts: list[Buffer], size: int) -> tuple[list[Buffer], int]:
        crc = 0
        for part in parts:
            crc = crc32(part, crc)
        return self._compress(parts, size), crc

    def _end_chunk(self) -> None:
        records = self._builder
        if records.num_messages == 0:
            return
        self._stats.chunk_count += 1
        parts = records.end()
        packed = (
            self._pool.submit(self._pack, parts, records.count)
            if self._pool
            else self._pack(parts, records.count)
        )
        chunk = _PendingChunk(records, packed)
        self._builder = _ChunkRecords()
        self._emit(lambda: self._write_chunk(chunk))

    def _write_chunk(self, pending: _PendingChunk) -> None:
        """Write a chunk and its message indexes as ``mcap.writer.Writer`` lays them out.

        The chunk record's fixed fields are packed here and its data handed to the stream as
        it is: ``Chunk.write`` into a ``RecordBuilder`` copied the megabytes of every chunk
        twice more (the same bytes; a test compares them with mcap's).
        """
        packed = pending.packed
        compressed, crc = packed.result() if isinstance(packed, Future) else packed
        size = sum(len(piece) for piece in compressed)
        name = self._compression.record_name.encode()
        body = 8 + 8 + 8 + 4 + 4 + len(name) + 8 + size
        head = struct.pack(
            f"<BQQQQII{len(name)}sQ",
            Opcode.CHUNK,
            body,
            pending.start_time,
            pending.end_time,
            pending.uncompressed_size,
            crc,
            len(name),
            name,
            size,
        )
        index = ChunkIndex(
            message_start_time=pending.start_time,
            message_end_time=pending.end_time,
            chunk_start_offset=self._pos,
            chunk_length=1 + 8 + body,
            message_index_offsets={},
            message_index_length=0,
            compression=self._compression.record_name,
            compressed_size=size,
            uncompressed_size=pending.uncompressed_size,
        )
        self._write(head)
        for piece in compressed:
            self._write(piece)
        rb = RecordBuilder()
        start = self._pos
        for channel_id, message_index in pending.indices.items():
            index.message_index_offsets[channel_id] = start + rb.count
            message_index.write(rb)
        index.message_index_length = rb.count
        self._write(rb.end())
        self._chunk_indices.append(index)

    # -- the end -------------------------------------------------------------------------

    def finish(self) -> None:
        """Write the last chunk, the summary and the footer (the stream stays open)."""
        self._end_chunk()
        self._write_records(DataEnd(0).write)
        self._drain()
        self._write_summary()
        self.close()

    def _write_summary(self) -> None:
        summary_start = self._pos
        rb = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records: Sequence[object]) -> None:
            begin = rb.count
            for record in records:
                record.write(rb)  # type: ignore[attr-defined]
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + begin,
                    group_length=rb.count - begin,
                )
            )

        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        group(Opcode.STATISTICS, [self._stats])
        group(Opcode.CHUNK_INDEX, list(self._chunk_indices))
        group(Opcode.ATTACHMENT_INDEX, [])
        group(Opcode.METADATA_INDEX, list(self._metadata_indices))
        summary_offset_start = summary_start + rb.count
        for offset in offsets:
            offset.write(rb)
        summary = rb.end()
        crc = crc32(summary)
        crc = crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start),
            crc,
        )
        self._write(summary)
        Footer(
            summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc
        ).write(rb)
        self._write(rb.end())
        self._write(MCAP0_MAGIC)

    def close(self) -> None:
        """Stop the threads; after an error, without waiting for work still queued."""
        for pool in (self._pool, self._io):
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)
        self._pool = self._io = None
        self._in_flight.clear()
