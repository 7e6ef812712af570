"""The rerun binary where rerun-sdk's rerun_cli package keeps it: fails when that changes."""

from __future__ import annotations

import os
import subprocess
from importlib.metadata import version

from afford_logs.viz.rerun_binary import packaged_rerun_binary, rerun_executable


def test_rerun_sdk_ships_the_binary_inside_rerun_cli() -> None:
    binary = packaged_rerun_binary()
    assert binary is not None, "rerun-sdk no longer keeps its binary beside rerun_cli/__init__.py"
    assert os.access(binary, os.X_OK)
    assert rerun_executable() == [str(binary)]
    out = subprocess.run([str(binary), "--version"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and version("rerun-sdk") in out.stdout
