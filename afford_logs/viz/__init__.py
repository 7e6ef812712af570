"""Rerun logging of recordings and predictions (the only package that imports rerun).

Public API, loaded lazily so that importing :mod:`afford_logs.viz` does not import rerun:
:class:`RerunLogger` (``infer --rrd``) and :func:`view_recording` (``afford-logs view``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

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
