"""The rerun executable that rerun-sdk installs, found where its ``rerun_cli`` package keeps it.

``rerun_cli`` has no public API for the binary's path: its ``__main__`` runs ``rerun`` from
beside ``rerun_cli/__init__.py``. ``view --serve`` needs the binary itself, not
``python -m rerun_cli``, so that stopping the process stops the server. This is the only
place that relies on the layout; tests/viz/test_rerun_binary.py fails when rerun-sdk changes it.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from afford_logs.errors import OutputError


def packaged_rerun_binary() -> Path | None:
    """Return the rerun binary inside the installed ``rerun_cli`` package, or None."""
    try:
        import rerun_cli
    except ImportError:
        return None
    binary = Path(rerun_cli.__file__).parent / ("rerun.exe" if os.name == "nt" else "rerun")
    return binary if binary.is_file() else None


def rerun_executable() -> list[str]:
    """Return the command that runs rerun: the packaged binary, else ``rerun`` on the PATH.

    Raises:
        OutputError: neither exists.
    """
    binary = packaged_rerun_binary()
    if binary is not None:
        return [str(binary)]
    found = shutil.which("rerun")
    if found is None:
        raise OutputError("the rerun executable was not found; reinstall rerun-sdk")
    return [found]
