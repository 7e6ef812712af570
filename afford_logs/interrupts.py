"""SIGTERM and SIGHUP unwind like Ctrl-C, so that every temporary output is removed.

Python turns SIGINT into :class:`KeyboardInterrupt`, which runs every ``finally`` and context
manager on its way out: :func:`afford_logs.atomic.atomic_output` deletes its temporary file,
the Rerun logger aborts its ``.rrd``, ``batch`` kills its workers. SIGTERM (``kill``, a CI
timeout, a container stop) and SIGHUP (the terminal closed) kill the process outright by
default and leave ``*.partial`` files behind. :func:`signals_as_interrupt` raises
:class:`Terminated`, a KeyboardInterrupt, for them instead: one code path for all three, and
the command line exits with 128 + the signal number (143 for SIGTERM) like a killed process.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

#: the signals that unwind like Ctrl-C while :func:`signals_as_interrupt` is active
SIGNALS: tuple[signal.Signals, ...] = (signal.SIGTERM, signal.SIGHUP)


class Terminated(KeyboardInterrupt):
    """The process received SIGTERM or SIGHUP; ``signum`` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)

    @property
    def exit_code(self) -> int:
        """The exit status of a process ended by this signal in a shell (128 + number)."""
        return 128 + self.signum


def exit_code(interrupt: KeyboardInterrupt) -> int:
    """130 for Ctrl-C (SIGINT), 128 + the signal number for :class:`Terminated`."""
    return interrupt.exit_code if isinstance(interrupt, Terminated) else 128 + signal.SIGINT


def interrupt_behind(err: BaseException) -> KeyboardInterrupt | None:
    """The Ctrl-C / SIGTERM that ``err`` was raised while handling, if any.

    An interrupt can land inside the standard library's own clean-up and come out as another
    error: ``Thread.join`` interrupted just as the thread ends releases its lock twice and
    raises ``RuntimeError: cannot release un-acquired lock`` (CPython bpo-45274, bpo-46726),
    with the KeyboardInterrupt as its ``__context__``. The command was interrupted all the same.
    """
    seen: set[int] = set()
    cause: BaseException | None = err
    while cause is not None and id(cause) not in seen:
        if isinstance(cause, KeyboardInterrupt):
            return cause
        seen.add(id(cause))
        cause = cause.__cause__ or cause.__context__
    return None


@contextmanager
def signals_as_interrupt() -> Iterator[None]:
    """Raise :class:`Terminated` on SIGTERM / SIGHUP while the block runs (main thread only).

    The previous handlers come back afterwards. Once one signal arrived, later ones are
    ignored, so that the clean-up it started is not cut short by a second ``kill``.
    """
    if threading.current_thread() is not threading.main_thread():
        yield  # handlers can only be set from the main thread; signals go there anyway
        return

    def handler(signum: int, frame: Any) -> None:
        for sig in SIGNALS:
            signal.signal(sig, signal.SIG_IGN)
        raise Terminated(signum)

    previous: dict[signal.Signals, Callable[..., Any] | int | None] = {}
    for sig in SIGNALS:
        previous[sig] = signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)
