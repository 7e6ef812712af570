"""An MCAP writer that compresses its chunks on worker threads, byte for byte mcap's own.

mcap's ``Writer`` compresses each chunk, computes its CRC and writes it on the caller's thread,
which in ``convert`` (a 5 MB point cloud per frame) is most of the run. :class:`ChunkedWriter`
lays out the file exactly as ``mcap.writer.Writer`` with its defaults does (same chunking rule,
records, indexes, summary, CRCs), but hands each full chunk to a pool: compression and CRC run
on ``workers`` threads (lz4, zstandard and zlib release the GIL), and one more thread writes the
finished chunks to the stream in order. The bytes do not depend on ``workers`` (a test
compares them with mcap's ``Writer``); at most ``2 * workers + 2`` chunks are in flight.
"""

from __future__ import annotations

import struct
import zlib
from collections import OrderedDict, defaultdict, deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from enum import Enum
from typing import IO

from mcap._chunk_builder import ChunkBuilder
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC

CHUNK_SIZE = 1024 * 1024  # mcap's default: a chunk ends once it holds more than this


class Compression(Enum):
    """Compression of the MCAP chunks (``--compression``): the value is the CLI's spelling."""

    LZ4 = "lz4"
    ZSTD = "zstd"
    NONE = "none"

    @property
    def record_name(self) -> str:
        """The chunk record's ``compression`` field ("" for none)."""
        return "" if self is Compression.NONE else self.value


def _compressor(compression: Compression) -> Callable[[bytes], bytes]:
    if compression is Compression.LZ4:
        import lz4.frame

        return lz4.frame.compress  # type: ignore[no-any-return]
    if compression is Compression.ZSTD:
        import zstandard

        return zstandard.compress  # type: ignore[no-any-return]
    return bytes


class _PendingChunk:
    """A full chunk on its way to the stream: its records, indexes and the compression job."""

    def __init__(
        self, builder: ChunkBuilder, packed: Future[tuple[bytes, int]] | tuple[bytes, int]
    ) -> None:
        self.start_time = builder.message_start_time
        self.end_time = builder.message_end_time
        self.indices: dict[int, MessageIndex] = dict(builder.message_indices)
        self.uncompressed_size = 0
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
        self._builder = ChunkBuilder()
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

    def _write(self, data: bytes) -> None:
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
        self._builder.add_schema(schema)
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
        self._builder.add_channel(channel)
        self._maybe_end_chunk()
        return channel_id

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        stats = self._stats
        if stats.message_count == 0:
            stats.message_start_time = log_time
        else:
            stats.message_start_time = min(log_time, stats.message_start_time)
        stats.message_end_time = max(log_time, stats.message_end_time)
        stats.channel_message_counts[channel_id] += 1
        stats.message_count += 1
        self._builder.add_message(
            Message(
                channel_id=channel_id,
                log_time=log_time,
                data=data,
                publish_time=publish_time,
                sequence=sequence,
            )
        )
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

    def _pack(self, data: bytes) -> tuple[bytes, int]:
        return self._compress(data), zlib.crc32(data)

    def _end_chunk(self) -> None:
        if self._builder.num_messages == 0:
            return
        self._stats.chunk_count += 1
        data = self._builder.end()
        packed = self._pool.submit(self._pack, data) if self._pool else self._pack(data)
        chunk = _PendingChunk(self._builder, packed)
        chunk.uncompressed_size = len(data)
        self._builder.reset()
        self._emit(lambda: self._write_chunk(chunk))

    def _write_chunk(self, pending: _PendingChunk) -> None:
        """Write a chunk and its message indexes as ``mcap.writer.Writer`` lays them out.

        The chunk record's fixed fields are packed here and its data handed to the stream as
        it is: ``Chunk.write`` into a ``RecordBuilder`` copied the megabytes of every chunk
        twice more (the same bytes; a test compares them with mcap's).
        """
        packed = pending.packed
        compressed, crc = packed.result() if isinstance(packed, Future) else packed
        name = self._compression.record_name.encode()
        body = 8 + 8 + 8 + 4 + 4 + len(name) + 8 + len(compressed)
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
            len(compressed),
        )
        index = ChunkIndex(
            message_start_time=pending.start_time,
            message_end_time=pending.end_time,
            chunk_start_offset=self._pos,
            chunk_length=1 + 8 + body,
            message_index_offsets={},
            message_index_length=0,
            compression=self._compression.record_name,
            compressed_size=len(compressed),
            uncompressed_size=pending.uncompressed_size,
        )
        self._write(head)
        self._write(compressed)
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
        crc = zlib.crc32(summary)
        crc = zlib.crc32(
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
