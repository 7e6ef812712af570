"""Install afford-logs with ``pip install .`` (not editable) into a fresh virtual environment
and run it from an empty folder, as a user would after installing the package.

    python .ci/install_check.py          # from the repository root (make install-check)

Checks, from an empty folder with the fresh environment's ``bin`` first on PATH:
``afford-logs --version``, ``afford-logs synth recording r.bag --frames 5``, ``afford-logs
infer r.bag -o o.mcap --labels grasp`` (the shipped model), that ``afford_logs`` is imported
from the fresh environment and not from this checkout, and that ``python -c "import cli"``
fails (the click layer installs as ``afford_logs.cli``, never as a top-level ``cli``).

The fresh environment does not download or reinstall the dependencies (torch alone is
gigabytes): pip runs with ``--no-deps --no-build-isolation``, and a ``.pth`` file in the new
environment's site-packages appends the running interpreter's site-packages to its path, so
torch, open3d and the rest, and setuptools for the build, come from the environment running
this script. A ``.pth`` line only adds a directory, it does not run the ``.pth`` files inside
it, so this checkout's editable install is not seen. The package is built from a copy of
the sources, so the checkout gets no ``build/`` or ``*.egg-info``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SKIP = (".git", ".venv", "build", "dist", "demo-out", "out", "*.egg-info", "__pycache__")
SKIP += (".pytest_cache", ".ruff_cache", ".mypy_cache", "*.rrd", "*.mcap", "*.bag")


class CheckFailed(Exception):
    """One step of the check did not do what an installed package must."""


def make_env(path: Path) -> Path:
    """Create a virtual environment at ``path`` that sees this interpreter's packages."""
    venv.create(path, with_pip=False, symlinks=os.name != "nt")
    python = path / "bin" / "python"
    site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    ours = dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib"))
    (Path(site) / "_afford_logs_parent_env.pth").write_text("\n".join(ours) + "\n")
    return python


def run(args: list[str], *, cwd: Path, env: dict[str, str], expect_fail: bool = False) -> str:
    """Run one command; return its output, CheckFailed when its exit status is not expected."""
    t0 = time.perf_counter()
    proc = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True)
    out = proc.stdout + proc.stderr
    shown = " ".join(Path(a).name if a.startswith("/") else a for a in args)
    print(f"  {time.perf_counter() - t0:5.1f} s  {shown}  -> exit {proc.returncode}", flush=True)
    if (proc.returncode != 0) != expect_fail:
        tail = "\n    ".join(out.strip().splitlines()[-15:])
        want = "fail" if expect_fail else "succeed"
        raise CheckFailed(f"`{shown}` should {want}; it exited {proc.returncode}:\n    {tail}")
    return out


def check(work: Path) -> None:
    """Build, install and run; raise CheckFailed at the first step that goes wrong."""
    src = work / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(*SKIP))
    python = make_env(work / "env")
    bin_dir = python.parent
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(PATH=f"{bin_dir}{os.pathsep}{env.get('PATH', '')}", VIRTUAL_ENV=str(bin_dir.parent))
    env.update(HF_HUB_OFFLINE="1", TRANSFORMERS_OFFLINE="1", PIP_NO_INPUT="1")
    pip = [sys.executable, "-m", "pip", "--python", str(python), "--disable-pip-version-check"]
    run([*pip, "install", "-q", "--no-deps", "--no-build-isolation", str(src)], cwd=work, env=env)
    empty = work / "empty"
    empty.mkdir()
    exe = str(bin_dir / "afford-logs")
    version = run([exe, "--version"], cwd=empty, env=env)
    if "version" not in version:
        raise CheckFailed(f"afford-logs --version printed {version.strip()!r}")
    where = run(
        [str(python), "-c", "import afford_logs; print(afford_logs.__file__)"], cwd=empty, env=env
    )
    if not Path(where.strip()).is_relative_to(bin_dir.parent):
        raise CheckFailed(
            f"afford_logs was imported from {where.strip()}, not the fresh environment"
        )
    run([exe, "synth", "recording", "r.bag", "--frames", "5"], cwd=empty, env=env)
    run([exe, "infer", "r.bag", "-o", "o.mcap", "--labels", "grasp"], cwd=empty, env=env)
    if not (empty / "o.mcap").is_file():
        raise CheckFailed("infer wrote no o.mcap")
    no_cli = run([str(python), "-c", "import cli"], cwd=empty, env=env, expect_fail=True)
    if "No module named 'cli'" not in no_cli:
        raise CheckFailed(f"`import cli` failed for another reason: {no_cli.strip()[-300:]}")


def main() -> int:
    t0 = time.perf_counter()
    print("install check: pip install . into a fresh environment, run from an empty folder")
    with tempfile.TemporaryDirectory(prefix="afford-logs-install-") as tmp:
        try:
            check(Path(tmp))
        except CheckFailed as err:
            print(f"install check FAILED: {err}", file=sys.stderr)
            return 1
    print(f"install check passed in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
