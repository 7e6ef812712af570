"""MCAP output: ROS 2 profile, ``cdr`` messages, ``ros2msg`` schemas.

Files written here open in Foxglove, in Rerun (``rerun file.mcap``) and with ``ros2 bag play``
without afford-logs. The messages come as CDR bytes, built by :mod:`afford_logs.io.ros_msgs`
and :mod:`afford_logs.io.pointcloud2`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import IO, TYPE_CHECKING

from afford_logs.errors import ConfigError, OutputError
from afford_logs.io.layouts import METADATA_NAME
from afford_logs.io.mcap_chunks import ChunkedWriter, Compression
from afford_logs.io.ros import ros2_msgdef, shared_ros2_store

if TYPE_CHECKING:
    from afford_logs.io.messages import RosMessage


__all__ = [
    "CAMERA_INFO_MSGDEF",
    "METADATA_NAME",
    "Compression",
    "POINTCLOUD2_MSGDEF",
    "TF_MESSAGE_MSGDEF",
    "McapRos2Writer",
    "msgdef_of",
]


def msgdef_of(msgtype: str) -> str:
    """Return the ros2msg text of a standard ROS 2 message type (with dependencies)."""
    return ros2_msgdef(shared_ros2_store(), msgtype)


POINTCLOUD2_MSGDEF: str = msgdef_of("sensor_msgs/msg/PointCloud2")
CAMERA_INFO_MSGDEF: str = msgdef_of("sensor_msgs/msg/CameraInfo")
TF_MESSAGE_MSGDEF: str = msgdef_of("tf2_msgs/msg/TFMessage")


class McapRos2Writer:
    """Write ROS 2 messages into an MCAP stream; use as a context manager.

    Schemas and channels are registered on first use: ``write(topic=..., msgtype=..., cdr=...)``
    is all a caller needs. ``msgdef`` is only needed for types the ROS 2 Humble typestore lacks.
    ``workers``: threads compressing the chunks (:class:`afford_logs.io.mcap_chunks.ChunkedWriter`;
    the bytes written are the same for any count, 0 compresses on the calling thread).
    """

    def __init__(
        self,
        stream: IO[bytes],
        *,
        profile: str = "ros2",
        library: str = "afford-logs",
        compression: Compression | str = Compression.LZ4,
        workers: int = 0,
    ) -> None:
        self._writer = ChunkedWriter(
            stream, compression=compression_of(compression), workers=workers
        )
        self._writer.start(profile=profile, library=library)
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self._sequence: dict[int, int] = {}
        self._finished = False

    def add_schema_text(self, msgtype: str, msgdef: str) -> int:
        """Register the ros2msg schema of ``msgtype`` (once) and return its id."""
        if msgtype not in self._schemas:
            self._schemas[msgtype] = self._writer.register_schema(
                name=msgtype, encoding="ros2msg", data=msgdef.encode()
            )
        return self._schemas[msgtype]

    def _schema_id(self, msgtype: str, msgdef: str | None) -> int:
        if msgtype in self._schemas:
            return self._schemas[msgtype]
        if msgdef is None:
            try:
                msgdef = msgdef_of(msgtype)
            except Exception as err:  # rosbags TypesysError: unknown type
                raise OutputError(
                    f"message type {msgtype} is not a standard ROS 2 type; pass its msgdef"
                ) from err
        return self.add_schema_text(msgtype, msgdef)

    def channel(
        self, topic: str, msgtype: str, *, msgdef: str | None = None, latched: bool = False
    ) -> int:
        """Register (once) and return the channel id of ``topic`` with ``msgtype``."""
        key = (topic, msgtype)
        if key not in self._channels:
            schema_id = self._schema_id(msgtype, msgdef)
            metadata = {"offered_qos_profiles": _LATCHED_QOS} if latched else {}
            self._channels[key] = self._writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=schema_id, metadata=metadata
            )
        return self._channels[key]

    def write(
        self,
        *,
        topic: str,
        msgtype: str,
        cdr: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
        msgdef: str | None = None,
    ) -> None:
        """Write one CDR-encoded message (registering schema and channel on first use)."""
        channel_id = self.channel(topic, msgtype, msgdef=msgdef, latched=topic == "/tf_static")
        seq = self._sequence.get(channel_id, 0)
        self._sequence[channel_id] = seq + 1
        self._writer.add_message(
            channel_id=channel_id,
            log_time=int(log_time_ns),
            data=cdr,
            publish_time=int(log_time_ns if publish_time_ns is None else publish_time_ns),
            sequence=seq,
        )

    def write_message(self, msg: RosMessage) -> None:
        """Write a :class:`afford_logs.io.messages.RosMessage` unchanged."""
        self.write(
            topic=msg.topic,
            msgtype=msg.msgtype,
            cdr=msg.cdr,
            log_time_ns=msg.log_time_ns,
            publish_time_ns=msg.publish_time_ns,
            msgdef=msg.msgdef,
        )

    def write_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write an MCAP metadata record (string map)."""
        self._writer.add_metadata(name=name, data=dict(data))

    def finish(self) -> None:
        """Write the summary and footer; the stream stays open."""
        if not self._finished:
            self._writer.finish()
            self._finished = True

    def __enter__(self) -> McapRos2Writer:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *_: object) -> None:
        if exc_type is None:
            self.finish()
        else:  # a failed run leaves the stream to the caller's clean-up
            self._writer.close()


def compression_of(value: Compression | str) -> Compression:
    """The :class:`Compression` named ``value`` (lz4, zstd, none); ConfigError otherwise."""
    if isinstance(value, Compression):
        return value
    try:
        return Compression(str(value).lower())
    except ValueError:
        names = ", ".join(c.value for c in Compression)
        raise ConfigError(f"--compression {value}: not one of {names}") from None


_LATCHED_QOS = (
    "- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1\n"
    "  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n"
    "  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n"
    "  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n"
    "  avoid_ros_namespace_conventions: false"
)
