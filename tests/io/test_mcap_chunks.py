"""ChunkedWriter writes the bytes of mcap's own Writer, whatever its number of threads."""

from __future__ import annotations

import io

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from afford_logs.io.mcap_chunks import ChunkedWriter, Compression

_MCAP_TYPES = {
    Compression.LZ4: CompressionType.LZ4,
    Compression.ZSTD: CompressionType.ZSTD,
    Compression.NONE: CompressionType.NONE,
}


def _write(writer: Writer | ChunkedWriter) -> None:
    """A convert-like stream: metadata, two channels, big clouds and small infos interleaved.

    ChunkedWriter is given the clouds as bytes, bytearray and memoryview in turn (what convert
    passes: the bytearray a cloud is built in), mcap's Writer as bytes.
    """
    ours = isinstance(writer, ChunkedWriter)
    rng = np.random.default_rng(0)
    writer.start(profile="ros2", library="test")
    writer.add_metadata("afford_logs", {"layout": "x"})
    s1 = writer.register_schema("a/msg/A", "ros2msg", b"int32 a")
    c1 = writer.register_channel("/cloud", "cdr", s1, {})
    s2 = writer.register_schema("b/msg/B", "ros2msg", b"int32 b")
    c2 = writer.register_channel("/info", "cdr", s2, {"k": "v"})
    for i in range(12):
        # compressible, and larger than a chunk every third frame
        size = 1_500_000 if i % 3 == 0 else 200_000
        cloud = rng.integers(0, 16, size, dtype=np.uint8).tobytes()
        data = (cloud, bytearray(cloud), memoryview(cloud))[i % 3] if ours else cloud
        writer.add_message(c2, 1000 * i, b"info%d" % i, 1000 * i, i)
        writer.add_message(c1, 1000 * i + 1, data, 1000 * i + 1, i)  # type: ignore[arg-type]
    writer.finish()


def _bytes_of_mcap(compression: Compression) -> bytes:
    buf = io.BytesIO()
    _write(Writer(buf, compression=_MCAP_TYPES[compression]))
    return buf.getvalue()


@pytest.mark.parametrize("compression", list(Compression))
def test_same_bytes_as_mcap_for_any_thread_count(compression: Compression) -> None:
    expected = _bytes_of_mcap(compression)
    for workers in (0, 1, 3):
        buf = io.BytesIO()
        _write(ChunkedWriter(buf, compression=compression, workers=workers))
        assert buf.getvalue() == expected, f"{compression} with {workers} workers"
    reader = make_reader(io.BytesIO(expected))
    assert sum(1 for _ in reader.iter_messages()) == 24
    summary = reader.get_summary()
    assert summary is not None and summary.statistics.chunk_count > 4
    assert {c.compression for c in summary.chunk_indexes} == {compression.record_name}


def test_a_failed_compression_is_raised_and_the_threads_stop() -> None:
    class Boom(Exception):
        pass

    writer = ChunkedWriter(io.BytesIO(), compression=Compression.LZ4, workers=2)

    def fail(parts: list[bytes], size: int) -> list[bytes]:
        raise Boom

    writer._compress = fail  # type: ignore[method-assign]
    writer.start()
    ch = writer.register_channel("/t", "cdr", writer.register_schema("a", "ros2msg", b""), {})
    with pytest.raises(Boom):
        for i in range(20):
            writer.add_message(ch, i, bytes(1_100_000), i)
        writer.finish()
    writer.close()
