"""Write outputs under a temporary name and rename them into place only when complete.

Dependency-free and at the top of the package so that every layer may use it: ``io`` for
recordings and MCAP, ``model`` (which may not import ``io``) for checkpoints, ``data`` for
datasets and pictures.
"""

from __future__ import annotations

import glob
import os
import shutil
import uuid
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from afford_logs.errors import OutputError


def _same_path(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    elif path.exists() or path.is_symlink():
        path.unlink(missing_ok=True)


@contextmanager
def atomic_output(
    path: Path | str, *, force: bool = False, inputs: Sequence[Path | str] = ()
) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it to ``path`` when the block succeeds.

    The temporary path does not exist yet: the caller creates a file or a folder there. On any
    error it is deleted, so no half-written output ever appears under the final name.

    Raises:
        OutputError: ``path`` equals one of ``inputs``, exists and ``force`` is false, or its
            folder does not exist.
    """
    path = Path(path)
    for src in inputs:
        if _same_path(path, Path(src)):
            raise OutputError(f"output {path} is the input recording; choose another output path")
    if (path.exists() or path.is_symlink()) and not force:
        raise OutputError(f"output {path} exists; pass --force to overwrite it")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"folder {parent} of output {path.name} does not exist; create it first")
    tmp = parent / f".{path.name}.{uuid.uuid4().hex[:8]}.partial"
    try:
        yield tmp
        if not (tmp.exists() or tmp.is_symlink()):
            raise OutputError(f"nothing was written for output {path}")
        if tmp.is_dir() or path.is_dir():
            _remove(path)  # os.replace cannot swap a folder with a file or a non-empty folder
        os.replace(tmp, path)
    except BaseException:
        _remove(tmp)
        raise


def remove_leftovers(path: Path | str) -> list[Path]:
    """Delete the temporary files of ``path`` that a killed process left behind; return them.

    A process killed outright (SIGKILL, a Ray worker stopped by its driver) never reaches the
    cleanup of :func:`atomic_output`; whoever killed it calls this for the outputs it was
    writing, once the process is gone.
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    found = sorted(parent.glob(f".{glob.escape(path.name)}.*.partial"))
    for tmp in found:
        _remove(tmp)
    return found
