"""ROS type stores and ROS 1 -> ROS 2 message conversion (rosbags does the serialisation).

Message builders and readers are in :mod:`afford_logs.io.ros_msgs`, images in
:mod:`afford_logs.io.images`.
"""

from __future__ import annotations

from functools import cache
from typing import TYPE_CHECKING, Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from afford_logs.errors import RecordingError
from afford_logs.io.rosbags_shim import migrate_message, same_wireformat

if TYPE_CHECKING:
    from afford_logs.io.rosbags_shim import Typestore

#: ROS 1 names that ROS 2 renamed (rosbags-convert does the same).
MSGTYPE_RENAMES = {"tf/msg/tfMessage": "tf2_msgs/msg/TFMessage"}


def ros1_store() -> Typestore:
    """Return a fresh ROS 1 Noetic typestore (callers may register custom types into it)."""
    return get_typestore(Stores.ROS1_NOETIC)


def ros2_store() -> Typestore:
    """Return a fresh ROS 2 Humble typestore (callers may register custom types into it)."""
    return get_typestore(Stores.ROS2_HUMBLE)


@cache
def shared_ros2_store() -> Typestore:
    """Return the process-wide ROS 2 typestore for standard types (do not register into it)."""
    return ros2_store()


def ros2_msgdef(store: Typestore, msgtype: str) -> str:
    """Return the ``ros2msg`` text of ``msgtype`` with its dependencies, as MCAP schemas hold it."""
    return store.generate_msgdef(msgtype, ros_version=2)[0]


def register_msgdef(store: Typestore, msgtype: str, msgdef: str) -> None:
    """Register ``msgtype`` (and its dependencies) from a message definition found in a bag."""
    if msgtype in store.fielddefs or not msgdef:
        return
    try:
        types = get_types_from_msg(msgdef, msgtype)
    except Exception as err:  # rosbags raises its own parse errors; any means the same here
        text = " ".join(str(err).split())[:200]  # a parse error quotes the whole text
        raise RecordingError(f"message definition of {msgtype} cannot be parsed: {text}") from err
    types = {k: v for k, v in types.items() if k not in store.fielddefs}
    types.pop("std_msgs/msg/Header", None)
    if types:
        store.register(types)


class Ros1ToRos2:
    """Convert ROS 1 serialised messages to ROS 2 CDR, registering custom types on the way."""

    def __init__(self) -> None:
        self.src = ros1_store()
        self.dst = ros2_store()
        self._converters: dict[str, Any] = {}
        self._cache: dict[str, object] = {}

    def add_type(self, msgtype: str, msgdef: str) -> str:
        """Make ``msgtype`` known on both sides; return its ROS 2 name."""
        register_msgdef(self.src, msgtype, msgdef)
        dst_type = MSGTYPE_RENAMES.get(msgtype, msgtype)
        if dst_type not in self.dst.fielddefs:
            text = self.src.generate_msgdef(msgtype, ros_version=2)[0]
            register_msgdef(self.dst, dst_type, text)
        return dst_type

    def to_cdr(self, msgtype: str, raw: bytes | memoryview) -> bytes:
        """Return the ROS 2 CDR bytes of one ROS 1 message of type ``msgtype``."""
        dst_type = MSGTYPE_RENAMES.get(msgtype, msgtype)
        conv = self._converters.get(msgtype)
        if conv is None:
            if same_wireformat(src=self.src, dst=self.dst, src_type=msgtype, dst_type=dst_type):

                def conv(data: bytes | memoryview, t: str = dst_type) -> bytes:
                    return bytes(self.dst.ros1_to_cdr(data, t))
            else:

                def conv(data: bytes | memoryview, t: str = dst_type) -> bytes:
                    msg = self.src.deserialize_ros1(data, msgtype)
                    new = migrate_message(
                        msg,
                        src=self.src,
                        dst=self.dst,
                        src_type=msgtype,
                        dst_type=t,
                        cache=self._cache,
                    )
                    return bytes(self.dst.serialize_cdr(new, t))

            self._converters[msgtype] = conv
        return conv(raw)  # type: ignore[no-any-return]
