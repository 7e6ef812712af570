"""The rosbags names afford-logs needs that rosbags does not export, behind one small API.

``rosbags.convert`` exports only ``convert`` and ``ConverterError``; the message-level ROS 1 ->
ROS 2 migration that rosbags-convert runs per message lives in ``rosbags.convert.converter``,
and the ``Typestore`` class (for annotations only) in ``rosbags.typesys.store``. Nothing else
of afford-logs imports them: a rosbags release that moves or changes them fails in
tests/io/test_rosbags_shim.py, and at run time with one line that says what to do.
"""

from __future__ import annotations

from functools import cache
from importlib.metadata import version
from typing import TYPE_CHECKING, Any

from afford_logs.errors import AffordLogsError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore as Typestore


@cache
def _converter(name: str) -> Any:
    converter: Any = None
    try:
        from rosbags.convert import converter
    except ImportError:
        pass
    fn = getattr(converter, name, None)
    if fn is None:
        raise AffordLogsError(
            f"rosbags {version('rosbags')} has no rosbags.convert.converter.{name}, which "
            "afford-logs uses to convert ROS 1 messages; install rosbags 0.11 (pip install "
            "'rosbags>=0.10,<0.12') or update afford_logs/io/rosbags_shim.py"
        )
    return fn


def same_wireformat(*, src: Typestore, dst: Typestore, src_type: str, dst_type: str) -> bool:
    """Return whether ROS 1 bytes of ``src_type`` convert to CDR of ``dst_type`` field for field."""
    fn = _converter("is_same_wireformat")
    return bool(fn(src, dst, src_type, dst_type))


def migrate_message(
    msg: object,
    *,
    src: Typestore,
    dst: Typestore,
    src_type: str,
    dst_type: str,
    cache: dict[str, object],
) -> object:
    """Return ``msg`` (a ``src`` object of ``src_type``) as a ``dst`` object of ``dst_type``.

    Fields ROS 2 dropped (``Header.seq``) are dropped, renamed types follow; ``cache`` keeps
    rosbags' per-type migration plans between calls.
    """
    fn = _converter("migrate_message")
    return fn(src, dst, src_type, dst_type, cache, msg)  # type: ignore[no-any-return]
