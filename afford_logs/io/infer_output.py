"""Check that an ``infer`` output MCAP is complete, without re-running anything.

``batch --resume`` skips a recording whose output exists under its final name. The atomic
rename of :mod:`afford_logs.atomic` means such a file was written to the end, but a file
can still be damaged later, come from another tool, or hold other labels; so before skipping,
this reads the output's summary and its ``/afford/frame`` messages (through the chunk index,
not the whole file) and compares them with what the run asks for.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from afford_logs.errors import RecordingError
from afford_logs.io.afford_msgs import FRAME_MSGTYPE, FRAME_TOPIC, POINTS_TOPIC, afford_typestore
from afford_logs.io.mcap_in import MCAP_MAGIC
from afford_logs.io.mcap_out import METADATA_NAME


@dataclass(frozen=True)
class InferOutputCheck:
    """What a complete output holds: processed frames and objects found in each."""

    path: Path
    frames: int
    objects_per_frame: list[int]
    depth_topic: str
    depth_messages: int


def expected_frames(depth_messages: int, *, stride: int = 1, max_frames: int | None = None) -> int:
    """Return how many frames ``infer`` processes from ``depth_messages`` depth images."""
    total = -(-depth_messages // stride)
    return min(total, max_frames) if max_frames is not None else total


def check_infer_output(
    path: str | Path,
    *,
    labels: Sequence[str],
    stride: int = 1,
    max_frames: int | None = None,
) -> InferOutputCheck:
    """Return the frame counts of a complete ``infer`` output; RecordingError says what is off.

    Complete means: an MCAP with a summary (the writer finished), the ``afford-logs`` metadata
    record naming the depth topic, one ``/afford/frame`` and one ``/afford/points`` message per
    frame ``infer`` would process from the carried depth images (``stride``, ``max_frames``),
    and every frame labelled with exactly ``labels`` (``none`` included, in order).
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    path = Path(path)
    try:
        with path.open("rb") as f:
            if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise RecordingError(f"{path} is not an MCAP file")
            f.seek(0)
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                raise RecordingError(f"{path} has no MCAP summary (not written to the end)")
            counts: dict[str, int] = {}
            for cid, channel in summary.channels.items():
                n = int(summary.statistics.channel_message_counts.get(cid, 0))
                counts[channel.topic] = counts.get(channel.topic, 0) + n
            record = {m.name: dict(m.metadata) for m in reader.iter_metadata()}.get(METADATA_NAME)
            depth_topic = _depth_topic(path, record)
            want = expected_frames(counts.get(depth_topic, 0), stride=stride, max_frames=max_frames)
            for topic in (FRAME_TOPIC, POINTS_TOPIC):
                if counts.get(topic, 0) != want or want == 0:
                    raise RecordingError(
                        f"{path} has {counts.get(topic, 0)} messages on {topic}, expected {want} "
                        f"(one per processed frame of {depth_topic})"
                    )
            objects_per_frame = []
            store = afford_typestore()
            for _, _, message in reader.iter_messages(topics=[FRAME_TOPIC]):
                try:
                    frame = store.deserialize_cdr(message.data, FRAME_MSGTYPE)
                except Exception as err:  # rosbags raises assorted errors on malformed CDR
                    raise RecordingError(
                        f"{path}: an {FRAME_TOPIC} message cannot be decoded: {err}"
                    ) from err
                if list(frame.labels) != list(labels):
                    raise RecordingError(
                        f"{path} was written for labels {', '.join(frame.labels)}, not "
                        f"{', '.join(labels)}"
                    )
                objects_per_frame.append(len(frame.objects))
    except (McapError, OSError, EOFError, ValueError, KeyError) as err:
        raise RecordingError(f"{path} is not a readable MCAP file: {err}") from err
    return InferOutputCheck(
        path=path,
        frames=len(objects_per_frame),
        objects_per_frame=objects_per_frame,
        depth_topic=depth_topic,
        depth_messages=counts.get(depth_topic, 0),
    )


def _depth_topic(path: Path, record: dict[str, str] | None) -> str:
    """The primary depth topic from the ``afford-logs`` metadata record (``streams``)."""
    if record is None:
        raise RecordingError(f"{path} has no {METADATA_NAME!r} metadata record (not from infer)")
    try:
        streams = json.loads(record.get("streams", "[]"))
        return str(streams[0]["depth_topic"])
    except (ValueError, LookupError, TypeError) as err:
        raise RecordingError(
            f"{path}: metadata record {METADATA_NAME!r} names no depth topic"
        ) from err
