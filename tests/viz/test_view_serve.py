"""``afford-logs view --serve`` as its own process: Ctrl-C and SIGTERM both stop the rerun server."""

from __future__ import annotations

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


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_serve_process_stops_its_server(tmp_path: Path, sig: signal.Signals) -> None:
    src = write_infer_like(tmp_path / "run-afford.mcap", frames=2)
    web, grpc = _free_port(), _free_port()
    cmd = [sys.executable, "-m", "afford_logs.cli.main", "view", str(src), "--serve"]
    cmd += ["--web-port", str(web), "--grpc-port", str(grpc)]
    with (tmp_path / "view.log").open("w") as log:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=log, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert re.search(rf"http://127\.0\.0\.1:{web}/", line), line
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
