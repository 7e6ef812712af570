"""Rerun logging of recordings and predictions (the only package that imports rerun).

Public API, loaded lazily so that importing :mod:`afford_logs.viz` does not import rerun:
:class:`RerunLogger` (``infer --rrd``) and :func:`view_recording` (``afford-logs view``).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

# Rerun's own log lines (a full disk, a viewer gone) would break afford-logs' one-line errors;
# afford-logs reports those itself. Set before any module here imports rerun, which reads it
# once; RUST_LOG=warn brings them back.
os.environ.setdefault("RUST_LOG", "off")

if TYPE_CHECKING:
    from afford_logs.viz.logger import RerunLogger
    from afford_logs.viz.view import view_recording

__all__ = ["RerunLogger", "view_recording"]


def __getattr__(name: str) -> Any:
    if name == "RerunLogger":
        from afford_logs.viz.logger import RerunLogger

        return RerunLogger
    if name == "view_recording":
        from afford_logs.viz.view import view_recording

        return view_recording
    raise AttributeError(f"module 'afford_logs.viz' has no attribute {name!r}")
