"""The package as a user gets it: ``pip install .`` (not editable) into a fresh environment,
then ``afford-logs`` from an empty folder; no top-level ``cli`` package is installed.

The steps live in .ci/install_check.py (also ``make install-check``); see there how the fresh
environment reuses this one's dependencies instead of reinstalling torch.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _install_check() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "install_check", ROOT / ".ci" / "install_check.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_pip_install_runs_from_an_empty_folder(tmp_path: Path) -> None:
    check = _install_check()
    try:
        check.check(tmp_path)
    except check.CheckFailed as err:
        pytest.fail(str(err), pytrace=False)
