"""Write outputs under a temporary name and rename them into place only when complete.

Dependency-free and at the top of the package so that every layer may use it: ``io`` for
recordings and MCAP, ``model`` (which may not import ``io``) for checkpoints, ``data`` for
datasets and pictures.
"""

from __future__ import annotations

import errno
import glob
import os
import shutil
import uuid
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from afford_logs.errors import AffordLogsError, OutputError


def _same_path(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def _inside(path: Path, folder: Path) -> bool:
    """Whether ``path`` is ``folder`` or lies under it (symlinks and ``..`` resolved)."""
    try:
        return path.resolve().is_relative_to(folder.resolve())
    except OSError:
        return False


def _remove(path: Path) -> None:
    """Delete a temporary output of ours: a file, or a folder we created."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    elif path.exists() or path.is_symlink():
        path.unlink(missing_ok=True)


#: errno values that mean the output's device is full (or the user's quota is)
_FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)
#: how writers that do not raise OSError say it: sqlite (apsw), Rerun's file sink (Rust)
_FULL_TEXT = ("no space left", "disk is full", "os error 28", "quota exceeded")


def out_of_space(err: BaseException) -> bool:
    """Whether ``err`` (or an error it was raised from) says the output device is full."""
    seen: BaseException | None = err
    for _ in range(8):  # the chain of causes, bounded
        if seen is None:
            return False
        if isinstance(seen, OSError) and seen.errno in _FULL:
            return True
        if any(text in str(seen).lower() for text in _FULL_TEXT):
            return True
        seen = seen.__cause__ or seen.__context__
    return False


def check_not_input(path: Path | str, *, inputs: Sequence[Path | str]) -> None:
    """Raise OutputError when ``path`` is one of ``inputs`` or lies inside an input folder."""
    path = Path(path)
    for src in map(Path, inputs):
        if _same_path(path, src):
            raise OutputError(f"output {path} is the input recording; choose another output path")
        if src.is_dir() and _inside(path, src):
            raise OutputError(
                f"output {path} is inside the input folder {src}; write it somewhere else"
            )


def check_output_path(
    path: Path | str, *, force: bool = False, inputs: Sequence[Path | str] = ()
) -> Path:
    """Refuse an output path that would destroy or write into something that is not ours.

    Raises:
        OutputError: ``path`` is one of ``inputs`` or lies inside an input folder; it exists
            as a folder or a special file (``--force`` replaces a regular file only, it never
            deletes a folder); it exists and ``force`` is false; its folder does not exist.
    """
    path = Path(path)
    check_not_input(path, inputs=inputs)
    if path.is_dir() and not path.is_symlink():
        raise OutputError(
            f"output {path} is an existing folder; --force replaces files only, never a "
            "folder: remove it yourself or choose another name"
        )
    if (path.exists() or path.is_symlink()) and not force:
        raise OutputError(f"output {path} exists; pass --force to overwrite it")
    if path.exists() and not path.is_file():
        raise OutputError(f"output {path} exists and is not a regular file; choose another name")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"folder {parent} of output {path.name} does not exist; create it first")
    return path


@contextmanager
def atomic_output(
    path: Path | str, *, force: bool = False, inputs: Sequence[Path | str] = ()
) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it to ``path`` when the block succeeds.

    The temporary path (``.<name>.<id>.partial``) does not exist yet: the caller creates a file
    or a folder there. On any error, Ctrl-C and SIGTERM included, it is deleted, so no
    half-written output ever appears under the final name; a full disk becomes an OutputError.

    Raises:
        OutputError: see :func:`check_output_path`; the device filled up while writing; the
            temporary output could not be created.
    """
    path = check_output_path(path, force=force, inputs=inputs)
    parent = path.parent if str(path.parent) else Path(".")
    tmp = parent / f".{path.name}.{uuid.uuid4().hex[:8]}.partial"
    try:
        yield tmp
        if not (tmp.exists() or tmp.is_symlink()):
            raise OutputError(f"nothing was written for output {path}")
        if path.is_dir() and not path.is_symlink():  # appeared while we wrote
            raise OutputError(f"output {path} became a folder while it was written; not replaced")
        if tmp.is_dir() and (path.exists() or path.is_symlink()):
            path.unlink()  # os.replace cannot put a folder in place of a file
        os.replace(tmp, path)
    except BaseException as err:
        _remove(tmp)
        if isinstance(err, AffordLogsError):
            raise  # already says what went wrong, and about which file
        if isinstance(err, Exception) and out_of_space(err):
            raise OutputError(
                f"no space left on the device of {path} while writing it (the temporary "
                "output was removed); free some space or write elsewhere"
            ) from err
        if isinstance(err, OSError) and _names(err, tmp, path):
            raise OutputError(
                f"cannot write output {path}: {err.strerror or err}; check the folder's permissions"
            ) from err
        raise


def _names(err: OSError, *paths: Path) -> bool:
    """Whether an OSError is about one of ``paths`` (or a file inside one of them)."""
    names = [Path(f) for f in (err.filename, err.filename2) if f]
    return any(n == p or _inside(n, p) for n in names for p in paths)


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
