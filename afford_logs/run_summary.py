"""Run summaries: the one JSON object ``convert``, ``infer`` and ``export`` print with ``--json``.

Scripts around afford-logs (CI jobs over a fleet's logs, dashboards) parse these, so the three
commands share one set of keys (:data:`RUN_KEYS`, documented in docs/json.md) with the same
meaning, ``null`` where a key does not apply to a command, and add a few of their own.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from afford_logs.infer import InferSummary

RUN_KEYS: tuple[str, ...] = (
    "command",  # "convert" | "infer" | "export"
    "input",  # the recording read
    "outputs",  # name -> path (or URL) of everything written
    "frames",  # depth frames processed
    "objects_per_frame",  # list of int, one per frame; null for convert (no localization)
    "median_ms",  # stage -> median milliseconds per frame
    "messages_in",  # input messages carried into the output MCAP; null for export
    "messages_out",  # messages written to the output MCAP, those included; null for export
    "labels",  # query labels, none last (infer); [] for convert and export
    "wall_s",  # seconds end to end
    "fps",  # frames / wall_s (null when wall_s is 0)
)


def run_summary(
    *,
    command: str,
    input: str,
    outputs: Mapping[str, str | None],
    frames: int,
    objects_per_frame: Sequence[int] | None,
    median_ms: Mapping[str, float],
    messages_in: int | None,
    messages_out: int | None,
    labels: Sequence[str],
    wall_s: float,
    **extra: Any,
) -> dict[str, Any]:
    """Return the summary dict: every key of :data:`RUN_KEYS`, then ``extra`` (JSON-able)."""
    out: dict[str, Any] = {
        "command": command,
        "input": str(input),
        "outputs": {k: str(v) for k, v in outputs.items() if v is not None},
        "frames": int(frames),
        "objects_per_frame": None
        if objects_per_frame is None
        else [int(n) for n in objects_per_frame],
        "median_ms": {k: _finite(v) for k, v in median_ms.items()},
        "messages_in": messages_in,
        "messages_out": messages_out,
        "labels": list(labels),
        "wall_s": float(wall_s),
        "fps": float(frames) / wall_s if wall_s > 0 else None,
    }
    clash = set(extra) & set(out)
    if clash:
        raise ValueError(f"extra keys {sorted(clash)} would replace shared summary keys")
    out.update(extra)
    return out


def _finite(value: float) -> float | None:
    v = float(value)
    return v if math.isfinite(v) else None


def convert_run(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The run summary of :func:`afford_logs.convert.convert_recording`'s result."""
    return run_summary(
        command="convert",
        input=summary["src"],
        outputs={"mcap": summary["dst"]},
        frames=summary["frames"],
        objects_per_frame=None,
        median_ms=summary["median_ms"],
        messages_in=summary["messages_carried"],
        messages_out=summary["messages_out"],
        labels=[],
        wall_s=summary["wall_s"],
        layout=str(summary["layout"]),
        points_topics=list(summary["points_topics"]),
        points_per_frame=float(summary["points_per_frame"]),
    )


def infer_run(summary: InferSummary) -> dict[str, Any]:
    """The run summary of an :class:`afford_logs.infer.InferSummary`."""
    d = summary.as_dict()
    return run_summary(
        command="infer",
        input=d["src"],
        outputs={"mcap": d["dst"], "rrd": d["rrd"], "viewer": d["viewer"]},
        frames=d["frames"],
        objects_per_frame=d["objects_per_frame"],
        median_ms=d["median_ms"],
        messages_in=d["messages_in"],
        messages_out=d["messages_out"],
        labels=d["labels"],
        wall_s=d["wall_s"],
        objects=d["dominant"],
        runtime=d["runtime"],
    )


def export_run(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The run summary of :func:`afford_logs.export.export_recording`'s result."""
    return run_summary(
        command="export",
        input=summary["src"],
        outputs={"pkl": summary["pkl"], "index": summary["index"]},
        frames=summary["frames"],
        objects_per_frame=summary["objects_per_frame"],
        median_ms=summary["median_ms"],
        messages_in=None,
        messages_out=None,
        labels=[],
        wall_s=summary["wall_s"],
        records=summary["objects"],
        views=summary["views"],
    )
