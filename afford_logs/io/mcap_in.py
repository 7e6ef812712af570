"""Read the MCAP files afford-logs writes (``convert`` and ``infer`` outputs) for viewing.

Bytes in, numpy out: :func:`read_messages` walks an MCAP in log-time order and decodes, with
mcap_ros2, only the message types the caller asks for; decoded messages become arrays through
:mod:`afford_logs.io.pointcloud2`, :mod:`afford_logs.io.images` and
:mod:`afford_logs.io.ros_msgs`. Recordings in other layouts are read by :mod:`afford_logs.io.bags`.
"""

from __future__ import annotations

import contextlib
import io
import math
from collections.abc import Collection, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from afford_logs.errors import AffordLogsError, RecordingError
from afford_logs.inputs import check_input, recover_hint
from afford_logs.io.layouts import METADATA_NAME

MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class ChannelInfo:
    """One channel of an MCAP file: topic, ROS 2 message type, message count."""

    topic: str
    msgtype: str
    count: int


@dataclass(frozen=True, eq=False)
class McapMessage:
    """One message: ``msg`` is the mcap_ros2-decoded object, or None when not asked to decode."""

    topic: str
    msgtype: str
    log_time_ns: int
    msg: Any


def _check_mcap(path: Path) -> None:
    check_input(path, what="MCAP", error=RecordingError)
    if not path.is_file():
        raise RecordingError(f"{path} does not exist or is not a file")
    with path.open("rb") as f:
        head = f.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        raise RecordingError(
            f"{path} is not an MCAP file (no MCAP magic); pass an output of "
            "`afford-logs convert` or `afford-logs infer`"
        )


def _reader(stream: IO[bytes], path: Path) -> Any:
    """An mcap reader that checks every chunk's CRC and refuses records longer than the file."""
    from mcap.reader import SeekingReader

    return SeekingReader(stream, validate_crcs=True, record_size_limit=path.stat().st_size)


def _damaged(path: Path, err: Exception, where: str = "") -> RecordingError:
    text = " ".join(str(err).split())[:300] or type(err).__name__
    return RecordingError(
        f"{path} is truncated or damaged{where} ({type(err).__name__}: {text}); "
        f"{recover_hint(path)}"
    )


def list_channels(path: str | Path) -> list[ChannelInfo]:
    """Return the channels of an MCAP file from its summary (scanning it when there is none)."""
    path = Path(path)
    _check_mcap(path)
    try:
        with path.open("rb") as f:
            reader = _reader(f, path)
            summary = reader.get_summary()
            if summary is not None and summary.statistics is not None:
                counts = summary.statistics.channel_message_counts
                return [
                    ChannelInfo(
                        topic=ch.topic,
                        msgtype=summary.schemas[ch.schema_id].name
                        if ch.schema_id in summary.schemas
                        else "",
                        count=int(counts.get(cid, 0)),
                    )
                    for cid, ch in sorted(summary.channels.items())
                ]
            found: dict[str, list[Any]] = {}
            for schema, channel, _ in reader.iter_messages(log_time_order=False):
                entry = found.setdefault(channel.topic, [schema.name if schema else "", 0])
                entry[1] += 1
            return [ChannelInfo(topic=t, msgtype=v[0], count=v[1]) for t, v in found.items()]
    except AffordLogsError:
        raise
    except Exception as err:  # mcap, lz4, zstd, struct, unicode: a damaged file
        raise _damaged(path, err) from err


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    """Return the MCAP metadata records of ``path`` (name -> string map); empty when none."""
    path = Path(path)
    _check_mcap(path)
    try:
        with path.open("rb") as f:
            return {m.name: dict(m.metadata) for m in _reader(f, path).iter_metadata()}
    except Exception as err:  # mcap, struct, unicode: a damaged file
        raise _damaged(path, err, " in its metadata") from err


def _streams(metadata: dict[str, dict[str, str]]) -> list[dict[str, Any]]:
    import json

    try:
        streams = json.loads(metadata.get(METADATA_NAME, {}).get("streams", "[]"))
    except ValueError:
        return []
    return [s for s in streams if isinstance(s, dict)] if isinstance(streams, list) else []


def depth_scales(metadata: dict[str, dict[str, str]]) -> dict[str, float]:
    """Return depth topic -> metres per raw unit from afford-logs' ``streams`` metadata."""
    out: dict[str, float] = {}
    for s in _streams(metadata):
        scale = s.get("depth_scale")
        # a damaged record's scale (text, nan, negative) is left out: the default is used
        if s.get("depth_topic") and isinstance(scale, int | float) and 0 < scale < math.inf:
            out[str(s["depth_topic"])] = float(scale)
    return out


def camera_info_topics(metadata: dict[str, dict[str, str]]) -> dict[str, str]:
    """Return image topic -> its CameraInfo topic from afford-logs' ``streams`` metadata."""
    out: dict[str, str] = {}
    for s in _streams(metadata):
        depth_info = s.get("camera_info_out") or s.get("info_topic")
        if s.get("depth_topic") and depth_info:
            out[str(s["depth_topic"])] = str(depth_info)
        if s.get("color_topic") and s.get("color_info_topic"):
            out[str(s["color_topic"])] = str(s["color_info_topic"])
    return out


def read_messages(
    path: str | Path,
    *,
    decode: Collection[str],
    topics: Collection[str] | None = None,
    end_ns: int | None = None,
) -> Iterator[McapMessage]:
    """Yield the messages of ``path`` in log-time order, decoding those whose type is in ``decode``.

    Messages of other types come with ``msg=None`` (their bytes are not parsed). ``end_ns``
    stops before the first message with a later log time. Raises :class:`RecordingError` on a
    file that is not MCAP, a truncated file, or a schema that cannot be parsed.
    """
    path = Path(path)
    _check_mcap(path)
    decoders: dict[int, Any] = {}
    last: int | None = None
    try:
        with path.open("rb") as f:
            reader = _reader(f, path)
            for schema, channel, message in reader.iter_messages(
                topics=list(topics) if topics is not None else None
            ):
                if end_ns is not None and message.log_time > end_ns:
                    return
                last = message.log_time
                msgtype = schema.name if schema is not None else ""
                msg = None
                if schema is not None and msgtype in decode:
                    decoder = decoders.get(schema.id)
                    if decoder is None:
                        decoder = decoders[schema.id] = _decoder(path, schema, channel)
                    try:
                        msg = decoder(message.data)
                    except Exception as err:  # mcap_ros2 raises plain struct/index errors
                        raise RecordingError(
                            f"{path}: message on {channel.topic} ({msgtype}) at "
                            f"{message.log_time} ns cannot be decoded: {_text(err)}"
                        ) from err
                yield McapMessage(
                    topic=channel.topic, msgtype=msgtype, log_time_ns=message.log_time, msg=msg
                )
    except AffordLogsError:
        raise
    except Exception as err:  # mcap, lz4, zstd, CRC, struct, unicode: a damaged file
        where = f" after log time {last} ns" if last is not None else ""
        raise _damaged(path, err, where) from err


def _text(err: BaseException) -> str:
    return " ".join(str(err).split())[:300] or type(err).__name__


def _decoder(path: Path, schema: Any, channel: Any) -> Any:
    """The mcap_ros2 decoder of a channel; RecordingError when its schema cannot be parsed."""
    from mcap_ros2.decoder import DecoderFactory

    try:
        # its schema parser prints the bad line to stderr before it raises; the error says it
        with contextlib.redirect_stderr(io.StringIO()):
            decoder = DecoderFactory().decoder_for(channel.message_encoding, schema)
    except Exception as err:  # mcap_ros2's schema parser raises its own errors
        raise RecordingError(
            f"{path}: the schema of {schema.name} (topic {channel.topic}) cannot be parsed: "
            f"{_text(err)}; {recover_hint(path)}"
        ) from err
    if decoder is None:
        raise RecordingError(
            f"{path}: topic {channel.topic} ({schema.name}) is not CDR with a "
            "ros2msg schema; afford-logs writes ROS 2 MCAP only"
        )
    return decoder
