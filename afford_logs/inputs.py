"""Inputs are regular files (or folders of them): refuse anything else before reading it.

A FIFO named ``run.bag`` blocks the first ``open`` forever; a symlink to ``/dev/zero`` named
``run.bag`` reads without end. Both are refused here, before a reader touches them, with one
line naming the path and what it is. Dependency-free, like :mod:`afford_logs.atomic`, so every
layer checks its inputs the same way.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from afford_logs.errors import AffordLogsError

_KINDS = (
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def special_kind(path: Path | str) -> str | None:
    """Return what ``path`` is when it is not a regular file or folder ("a FIFO", ...), else None.

    Symlinks are followed (a link to ``/dev/zero`` is a character device); a path that does not
    exist is None (the caller says that in its own words).
    """
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None
    for test, kind in _KINDS:
        if test(mode):
            return kind
    return None


def check_input(
    path: Path | str, *, what: str = "input", error: type[AffordLogsError] = AffordLogsError
) -> None:
    """Raise ``error`` when ``path`` (or, for a folder, a file in it) is not a regular file.

    Only the folder's own entries are looked at (a rosbag2 folder is flat). Nothing is opened.
    """
    path = Path(path)
    kind = special_kind(path)
    if kind is None and path.is_dir():
        try:
            entries = sorted(path.iterdir())
        except OSError as err:
            raise error(f"{what} folder {path} cannot be listed: {err.strerror}") from err
        for entry in entries:
            kind = special_kind(entry)
            if kind is not None:
                path = entry
                break
    if kind is not None:
        raise error(f"{what} {path} is {kind}, not a regular file; copy the data into a file first")


def recover_hint(path: Path | str) -> str:
    """The clause that tells a user how to rescue a damaged recording (``afford-logs recover``)."""
    path = Path(path)
    fixed = path.with_name(f"{path.stem}-fixed{path.suffix}")
    return f"rescue what is readable with `afford-logs recover {path} -o {fixed}`"
