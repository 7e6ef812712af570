"""Read an .rrd back with Rerun's own chunk reader (rerun.chunk.RrdReader); test helper."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any


def read_rrd(path: Path) -> dict[str, dict[str, Any]]:
    """Return entity path -> {"frames": sorted frame indices, "static": bool, component -> values}.

    Component values are flattened over rows: one list entry per row (the row's batch).
    """
    import rerun as rr

    out: dict[str, dict[str, Any]] = defaultdict(lambda: {"frames": set(), "static": False})
    for chunk in rr.chunk.RrdReader(path).stream():
        batch = chunk.to_record_batch()
        entry = out[chunk.entity_path]
        entry["static"] = entry["static"] or chunk.is_static
        names = batch.schema.names
        if "frame" in names:
            entry["frames"].update(int(x) for x in batch.column("frame").to_numpy())
        if "time" in names:
            entry.setdefault("time_type", str(batch.schema.field("time").type))
            times = batch.column("time").cast("int64").to_numpy()
            entry.setdefault("time_ns", []).extend(int(t) for t in times)
        for name in names:
            if ":" in name and not name.endswith(":buffer"):
                entry.setdefault(name, []).extend(batch.column(name).to_pylist())
    for entry in out.values():
        entry["frames"] = sorted(entry["frames"])
    return dict(out)


def blueprint_views(path: Path) -> dict[str, str]:
    """Return view name -> view class ("3D", "2D", "TimeSeries") of the .rrd's blueprint."""
    import rerun as rr

    reader = rr.chunk.RrdReader(path)
    (blueprint,) = reader.blueprints()
    views: dict[str, str] = {}
    for chunk in reader.stream(store=blueprint):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in batch.schema.names:
            names = batch.column("ViewBlueprint:display_name").to_pylist()
            kinds = batch.column("ViewBlueprint:class_identifier").to_pylist()
            for name, kind in zip(names, kinds, strict=True):
                views[name[0]] = kind[0]
    return views


def rerun_cli(*args: str) -> Any:
    """Run the rerun CLI of this Python environment and return the completed process."""
    import subprocess
    import sys

    return subprocess.run(
        [sys.executable, "-m", "rerun_cli", *args],
        capture_output=True,
        text=True,
        timeout=60,
        env={**__import__("os").environ, "RERUN_ANALYTICS": "0"},
    )
