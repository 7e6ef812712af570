"""Keep freed memory in the process heap, so per-frame arrays do not fault their pages in anew.

A frame's work allocates and frees the same arrays every frame: a 640x480 cloud is 3.7 MB, its
columns and masks 0.3-1.2 MB each. glibc's malloc serves large blocks by mmap (from 128 KB;
the threshold rises to the size of a block freed, up to 32 MB) and trims the top of its heap
once more than twice that threshold is free there, so a frame's arrays keep going back to the
system and faulting their pages in again, each one zeroed by the kernel. In a virtual machine
a page fault costs microseconds. On the 2-core development machine, measured with and without
these settings: infer's deproject took 6.5 ms a frame and 2.2 ms with them (a frame's geometry
61 -> 55 ms), and convert spent 2.4 s of CPU in the kernel and 1.4 s with them.

:func:`keep_freed_memory` sets malloc's options once per process (``mallopt``, what the
``MALLOC_*_`` environment variables set at start-up): blocks up to 32 MB come from the heap,
and up to 256 MB of freed heap is kept for the next frame. A process then stays at the size of
its largest frame's work instead of shrinking between frames. Nothing changes where the C
library is not glibc.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import threading

MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024  # glibc's largest: blocks under it come from the heap
TRIM_THRESHOLD_BYTES = 256 * 1024 * 1024  # freed heap kept before any is given back
TOP_PAD_BYTES = 16 * 1024 * 1024  # the heap grows by this much more than asked, at a time

_M_TRIM_THRESHOLD, _M_TOP_PAD, _M_MMAP_THRESHOLD = -1, -2, -3  # glibc's malloc.h
_lock = threading.Lock()
_applied: bool | None = None


def keep_freed_memory() -> bool:
    """Set this process's malloc to keep freed memory (see the module); once, idempotent.

    Returns whether the options are in effect (False where the C library has no glibc
    ``mallopt``). Called by the CLI, by ``infer_recording`` and ``convert_recording``, and in
    infer's geometry worker processes.
    """
    global _applied
    with _lock:
        if _applied is None:
            _applied = _set_options()
        return _applied


def _set_options() -> bool:
    name = ctypes.util.find_library("c")
    try:
        mallopt = ctypes.CDLL(name).mallopt
    except (OSError, AttributeError, TypeError):  # no C library found, or not glibc's
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return all(
        mallopt(option, value) == 1
        for option, value in (
            (_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES),
            (_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES),
            (_M_TOP_PAD, TOP_PAD_BYTES),
        )
    )
