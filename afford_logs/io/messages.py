"""Every message of a recording as ROS 2 CDR: what ``convert`` and ``infer`` carry over.

ROS 2 containers already hold CDR; ROS 1 bags are converted message by message with rosbags
(custom types registered from the definitions the bag stores, ``tf/tfMessage`` renamed), and
the images of SDK >= 2.49 bags, which strict parsers reject, are re-encoded from a tolerant parse.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

from afford_logs.errors import RecordingError
from afford_logs.io.images import parse_ros1_image
from afford_logs.io.ros import Ros1ToRos2, ros2_msgdef
from afford_logs.io.ros_msgs import IMAGE, encode_parsed_image

if TYPE_CHECKING:
    from afford_logs.io.containers import Container


@dataclass(frozen=True)
class RosMessage:
    """One message of a recording, converted to ROS 2 (CDR, little endian, 4-byte header)."""

    topic: str
    msgtype: str
    msgdef: str
    log_time_ns: int
    publish_time_ns: int
    cdr: bytes


def ros2_messages(container: Container, *, tolerant_images: bool) -> Iterator[RosMessage]:
    """Yield every message of ``container`` in log-time order as its ROS 2 type.

    ``tolerant_images``: parse ROS 1 images ignoring bytes after ``data`` (SDK >= 2.49 bags).

    Raises:
        RecordingError: a message that cannot be converted.
    """
    if container.is2:
        defs: dict[str, str] = {}
        for topic, msgtype, t_ns, raw in container.messages():
            if msgtype not in defs:
                defs[msgtype] = _ros2_def(container, msgtype, topic)
            yield RosMessage(topic, msgtype, defs[msgtype], t_ns, t_ns, bytes(raw))
        return
    conv = Ros1ToRos2()
    names: dict[str, tuple[str, str]] = {}
    for t in container.topics:
        if t.msgtype not in names:
            dst = conv.add_type(t.msgtype, container.msgdef(t.topic))
            names[t.msgtype] = (dst, ros2_msgdef(conv.dst, dst))
    for topic, msgtype, t_ns, raw in container.messages():
        dst, msgdef = names[msgtype]
        if tolerant_images and msgtype == IMAGE:
            cdr = encode_parsed_image(parse_ros1_image(raw, topic=topic))
        else:
            try:
                cdr = conv.to_cdr(msgtype, raw)
            except Exception as err:  # rosbags raises assorted errors on malformed data
                raise RecordingError(
                    f"message on {topic} ({msgtype}) cannot be converted to ROS 2: {err}"
                ) from err
        yield RosMessage(topic, dst, msgdef, t_ns, t_ns, cdr)


def _ros2_def(container: Container, msgtype: str, topic: str) -> str:
    try:
        return ros2_msgdef(container.typestore, msgtype)
    except Exception:  # unknown type without a stored definition: carry the stored text
        return container.msgdef(topic)
