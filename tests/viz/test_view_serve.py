"""``afford-logs view --serve`` as its own process: Ctrl-C and SIGTERM both stop the rerun server."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from test_view import write_infer_like


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


def _start_serve(tmp_path: Path) -> tuple[subprocess.Popen[str], int, int]:
    """``view --serve`` of a small infer output as a process: (process, web port, gRPC port)."""
    src = write_infer_like(tmp_path / "run-afford.mcap", frames=2)
    web, grpc = _free_port(), _free_port()
    cmd = [sys.executable, "-m", "afford_logs.cli.main", "view", str(src), "--serve"]
    cmd += ["--web-port", str(web), "--grpc-port", str(grpc)]
    # view's temporary folder under tmp_path: a view killed by a test leaves it behind there
    env = dict(os.environ, TMPDIR=str(tmp_path))
    with (tmp_path / "view.log").open("w") as log:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=log, text=True, env=env)
    return proc, web, grpc


def _wait_serving(proc: subprocess.Popen[str], web: int) -> None:
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert re.search(rf"http://127\.0\.0\.1:{web}/", line), line


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_serve_process_stops_its_server(tmp_path: Path, sig: signal.Signals) -> None:
    proc, web, grpc = _start_serve(tmp_path)
    try:
        _wait_serving(proc, web)
        assert _listening(web) and _listening(grpc)
        proc.send_signal(sig)
        code = proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == 0, (tmp_path / "view.log").read_text()[-2000:]
    # the rerun server (its own session, so the signal did not reach it) was stopped by view
    assert not _listening(web) and not _listening(grpc)


def _children(pid: int) -> list[int]:
    """Pids whose parent is ``pid`` (Linux /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # gone meanwhile
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal: Linux")
def test_serve_server_goes_when_view_is_killed(tmp_path: Path) -> None:
    """A SIGKILL to view (no cleanup runs) still stops the server: no port stays held."""
    import time

    proc, web, grpc = _start_serve(tmp_path)
    servers: list[int] = []
    try:
        _wait_serving(proc, web)
        servers = _children(proc.pid)
        assert servers, "view started no server process"
        proc.kill()
        proc.wait(timeout=20)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and (_listening(web) or _listening(grpc)):
            time.sleep(0.2)
        assert not _listening(web) and not _listening(grpc)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in servers:  # whatever the outcome, leave nothing running
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
