"""Read the MCAP files afford-logs writes (``convert`` and ``infer`` outputs) for viewing.

Bytes in, numpy out: :func:`read_messages` walks an MCAP in log-time order and decodes, with
mcap_ros2, only the message types the caller asks for; decoded messages become arrays through
:mod:`afford_logs.io.pointcloud2`, :mod:`afford_logs.io.images` and
:mod:`afford_logs.io.ros_msgs`. Recordings in other layouts are read by :mod:`afford_logs.io.bags`.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from afford_logs.errors import RecordingError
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
    if not path.is_file():
        raise RecordingError(f"{path} does not exist or is not a file")
    with path.open("rb") as f:
        head = f.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        raise RecordingError(
            f"{path} is not an MCAP file (no MCAP magic); pass an output of "
            "`afford-logs convert` or `afford-logs infer`"
        )


def list_channels(path: str | Path) -> list[ChannelInfo]:
    """Return the channels of an MCAP file from its summary (scanning it when there is none)."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    path = Path(path)
    _check_mcap(path)
    try:
        with path.open("rb") as f:
            reader = make_reader(f)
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
    except (McapError, ValueError, OSError, EOFError) as err:
        raise RecordingError(f"{path} is not a readable MCAP file: {err}") from err


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    """Return the MCAP metadata records of ``path`` (name -> string map); empty when none."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    path = Path(path)
    _check_mcap(path)
    try:
        with path.open("rb") as f:
            return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
    except (McapError, ValueError, OSError, EOFError) as err:
        raise RecordingError(f"{path} is not a readable MCAP file: {err}") from err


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
        if s.get("depth_topic") and float(s.get("depth_scale") or 0) > 0:
            out[str(s["depth_topic"])] = float(s["depth_scale"])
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
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = Path(path)
    _check_mcap(path)
    factory = DecoderFactory()
    decoders: dict[int, Any] = {}
    try:
        with path.open("rb") as f:
            reader = make_reader(f)
            for schema, channel, message in reader.iter_messages(
                topics=list(topics) if topics is not None else None
            ):
                if end_ns is not None and message.log_time > end_ns:
                    return
                msgtype = schema.name if schema is not None else ""
                msg = None
                if schema is not None and msgtype in decode:
                    decoder = decoders.get(schema.id)
                    if decoder is None:
                        decoder = factory.decoder_for(channel.message_encoding, schema)
                        if decoder is None:
                            raise RecordingError(
                                f"{path}: topic {channel.topic} ({msgtype}) is not CDR with a "
                                "ros2msg schema; afford-logs writes ROS 2 MCAP only"
                            )
                        decoders[schema.id] = decoder
                    try:
                        msg = decoder(message.data)
                    except Exception as err:  # mcap_ros2 raises plain struct/index errors
                        raise RecordingError(
                            f"{path}: message on {channel.topic} ({msgtype}) at "
                            f"{message.log_time} ns cannot be decoded: {err}"
                        ) from err
                yield McapMessage(
                    topic=channel.topic, msgtype=msgtype, log_time_ns=message.log_time, msg=msg
                )
    except (McapError, EOFError, OSError) as err:
        raise RecordingError(f"{path} is truncated or not a valid MCAP file: {err}") from err
