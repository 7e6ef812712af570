"""Signals: SIGTERM and Ctrl-C mid-run remove the temporary output; after SIGKILL nothing sits
under the final name and the leftover ``*.partial`` does not block the next run.

Each test runs the real command line in its own process and signals it once its temporary
output exists (before issue 16, SIGTERM left ``.NAME.ID.partial`` files behind).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def long_inputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A recording long enough to be caught mid-run, and its convert output."""
    from afford_logs.convert import convert_recording
    from afford_logs.data.scenes import synth_recording

    folder = tmp_path_factory.mktemp("signals")
    bag = folder / "long.bag"
    synth_recording(
        bag, layout="realsense-ros1", frames=150, objects=2, seed=5, progress=False,
        width=128, height=96, noise=False,
    )  # fmt: skip
    mcap = folder / "long.mcap"
    convert_recording(src=bag, dst=mcap, progress=False)
    return {"bag": bag, "mcap": mcap}


def _children(pid: int) -> list[int]:
    """Processes ``pid`` started (Linux /proc; empty elsewhere)."""
    found = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            found += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            continue
    return found


def _run_and_signal(args: list[str], out: Path, sig: int) -> tuple[int, str]:
    """Start ``afford-logs ARGS``, send ``sig`` once a temporary output exists in ``out``;
    every process it started (infer's geometry workers) must be gone after it."""
    cmd = [sys.executable, "-m", "afford_logs.cli.main", *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not list(out.rglob("*.partial")):
            if proc.poll() is not None:
                pytest.fail(f"{args[0]} ended before it was signalled: {proc.stderr.read()}")
            assert time.monotonic() < deadline, "no temporary output appeared"
            time.sleep(0.02)
        children = _children(proc.pid)
        proc.send_signal(sig)
        if sig == signal.SIGINT:  # Ctrl-C in a terminal reaches every process of the group
            for child in children:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(child, sig)
        _, err = proc.communicate(timeout=60)
        deadline = time.monotonic() + 30
        while [c for c in children if Path(f"/proc/{c}").exists() and _alive(c)]:
            assert time.monotonic() < deadline, f"{args[0]} left processes behind"
            time.sleep(0.05)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, err


def _alive(pid: int) -> bool:
    """``pid`` exists and is not a zombie (a child of the ended process not yet reaped)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.parametrize(
    ("command", "sig", "code"),
    [
        ("convert", signal.SIGTERM, 143),
        ("convert", signal.SIGINT, 130),
        ("infer", signal.SIGTERM, 143),
        ("infer", signal.SIGINT, 130),
        ("export", signal.SIGTERM, 143),
        ("view", signal.SIGTERM, 143),
    ],
)
def test_signal_removes_the_temporary_output(
    long_inputs: dict[str, Path], tmp_path: Path, command: str, sig: int, code: int
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    args = {
        "convert": ["convert", str(long_inputs["bag"]), "-o", str(out / "x.mcap"), "--quiet"],
        "infer": ["infer", str(long_inputs["bag"]), "-o", str(out / "x.mcap"), "--labels",
                  "grasp", "--quiet"],
        "export": ["export", str(long_inputs["bag"]), str(out / "ds"), "--quiet"],
        "view": ["view", str(long_inputs["mcap"]), "--save", str(out / "x.rrd")],
    }[command]  # fmt: skip
    returncode, err = _run_and_signal(args, out, sig)
    assert returncode == code, err
    assert "Traceback" not in err and "temporary outputs removed" in err
    assert [p.name for p in out.rglob("*")] == [], "an output or a temporary file was left"


def test_sigkill_leaves_nothing_under_the_final_name(
    long_inputs: dict[str, Path], tmp_path: Path
) -> None:
    from afford_logs.atomic import remove_leftovers

    out = tmp_path / "out"
    out.mkdir()
    dst = out / "x.mcap"
    args = ["convert", str(long_inputs["bag"]), "-o", str(dst), "--quiet"]
    returncode, _ = _run_and_signal(args, out, signal.SIGKILL)
    assert returncode == -signal.SIGKILL
    assert not dst.exists()
    left = [p.name for p in out.iterdir()]
    assert len(left) == 1 and left[0].startswith(".x.mcap.") and left[0].endswith(".partial")
    # the leftover does not block the next run, and the one function that knows the
    # naming finds it
    from afford_logs.convert import convert_recording

    convert_recording(src=long_inputs["bag"], dst=dst, progress=False)
    assert dst.is_file()
    assert [p.name for p in remove_leftovers(dst)] == left
    assert [p.name for p in out.iterdir()] == ["x.mcap"]


def test_terminated_is_a_keyboard_interrupt_with_the_exit_code() -> None:
    from afford_logs.interrupts import Terminated, exit_code, signals_as_interrupt

    before = signal.getsignal(signal.SIGTERM)  # not SIG_DFL once ray (test_batch) ran here
    with signals_as_interrupt(), pytest.raises(KeyboardInterrupt) as caught:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler raises before this ends
    assert isinstance(caught.value, Terminated) and exit_code(caught.value) == 143
    assert exit_code(KeyboardInterrupt()) == 130
    assert signal.getsignal(signal.SIGTERM) is before  # restored


_INTERRUPTED_CLEAN_UP = """
import sys, threading
import click
from cli.common import handle_errors

@click.command()
@handle_errors
def command():
    try:
        raise KeyboardInterrupt
    finally:  # the standard library's clean-up failing on the interrupt's way out
        threading.Lock().release()

command()
"""


def test_an_interrupt_that_a_clean_up_turns_into_another_error_still_exits_130() -> None:
    # Thread.join interrupted as its thread ends raises "cannot release un-acquired lock"
    # with the KeyboardInterrupt behind it (CI saw convert exit 1 with that message once)
    from afford_logs.interrupts import interrupt_behind

    root = Path(__file__).resolve().parents[1]
    done = subprocess.run(
        [sys.executable, "-c", _INTERRUPTED_CLEAN_UP], cwd=root, capture_output=True, text=True
    )
    assert done.returncode == 130, done.stderr
    assert "interrupted; temporary outputs removed" in done.stderr
    assert "unexpected" not in done.stderr and "Traceback" not in done.stderr
    try:
        try:
            raise KeyboardInterrupt
        finally:
            threading_error = RuntimeError("cannot release un-acquired lock")
            raise threading_error
    except RuntimeError as err:
        assert isinstance(interrupt_behind(err), KeyboardInterrupt)
    assert interrupt_behind(ValueError("no interrupt behind")) is None
