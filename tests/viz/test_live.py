"""Live viewing: ``infer --connect`` / ``view --connect`` / ``--spawn`` stream into a running viewer.

The viewer side is Rerun's own CLI, headless: ``rerun --port P --save COPY.rrd`` is a gRPC server
that accepts what the SDK streams and writes every message it receives to COPY.rrd. The tests
count the frames in that copy.
"""

from __future__ import annotations

import contextlib
import signal
import socket
import subprocess
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from frame_predictions import make_prediction
from test_view import write_infer_like
from viz_rrd_helpers import read_rrd

from afford_logs.cli.main import main
from afford_logs.errors import ConfigError, OutputError
from afford_logs.viz.live import DEFAULT_URL, check_live, grpc_url

LABELS = "grasp, contain, pourable"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _rerun_binary() -> str:
    import rerun_cli

    return str(Path(rerun_cli.__file__).parent / "rerun")


class Receiver:
    """A headless Rerun gRPC server on 127.0.0.1 that saves what it receives."""

    def __init__(self, copy: Path) -> None:
        self.copy = copy
        self.port = _free_port()
        self.log = copy.with_suffix(".log")
        with self.log.open("wb") as log:
            self.proc = subprocess.Popen(
                [_rerun_binary(), "--bind", "127.0.0.1", "--port", str(self.port)]
                + ["--save", str(copy)],
                stdout=subprocess.DEVNULL,
                stderr=log,
            )
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", self.port)) == 0:
                    return
            assert self.proc.poll() is None, self.log.read_text()[-2000:]
            time.sleep(0.1)
        raise AssertionError(f"rerun did not listen on {self.port}: {self.log.read_text()}")

    def stop(self) -> dict[str, dict]:
        """Ctrl-C the server once COPY.rrd has stopped growing; return the copy read back.

        The SDK's flush returns when the server has the messages; the server writes them to
        COPY.rrd on its own time, and a Ctrl-C before that cuts the copy short.
        """
        self._settle()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            self.proc.wait(timeout=20)
        with warnings.catch_warnings():  # a streamed copy has no footer; it is read in one scan
            warnings.filterwarnings("ignore", "RRD file has no footer")
            return read_rrd(self.copy)

    def _settle(self, *, quiet_s: float = 3.0, timeout_s: float = 60.0) -> None:
        size, since = -1, time.monotonic()
        deadline = since + timeout_s
        while time.monotonic() < deadline:
            now = self.copy.stat().st_size if self.copy.exists() else 0
            if now != size:
                size, since = now, time.monotonic()
            elif time.monotonic() - since >= quiet_s:
                return
            time.sleep(0.2)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)


@contextlib.contextmanager
def receiver(copy: Path) -> Iterator[Receiver]:
    r = Receiver(copy)
    try:
        yield r
    finally:
        r.kill()


@pytest.fixture(scope="module")
def scene_bag(synth_bag: Callable[..., Path]) -> Path:
    """A 3-frame synthetic RealSense recording (realsense-ros ROS 1 bag, 3 objects)."""
    return synth_bag("live", frames=3, objects=3, seed=1)


# ---------------------------------------------------------------- addresses


@pytest.mark.parametrize(
    ("given", "url"),
    [
        (None, DEFAULT_URL),
        ("", DEFAULT_URL),
        ("9000", "rerun+http://127.0.0.1:9000/proxy"),
        ("robot-7:9876", "rerun+http://robot-7:9876/proxy"),
        ("10.0.0.5:9877", "rerun+http://10.0.0.5:9877/proxy"),
        ("rerun+http://10.0.0.5:9877/proxy", "rerun+http://10.0.0.5:9877/proxy"),
        ("rerun+https://viewer.example.org", "rerun+https://viewer.example.org:9876/proxy"),
        ("rerun://[::1]:9000", "rerun://[::1]:9000/proxy"),
    ],
)
def test_grpc_url_forms(given: str | None, url: str) -> None:
    assert grpc_url(given) == url


@pytest.mark.parametrize(
    ("given", "match"),
    [
        ("http://host:9876", "expected a port"),
        ("host:port", "expected a port"),
        ("70000", "outside 1..65535"),
        ("rerun+http://host:9876/other", "ends in /proxy"),
    ],
)
def test_grpc_url_rejects(given: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        grpc_url(given)


def test_check_live_refuses_what_would_fail_silently(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ConfigError, match="pick one"):
        check_live(connect="", spawn=True)
    port = _free_port()  # nobody listens there
    with pytest.raises(OutputError, match=f"no Rerun viewer listens at .*:{port}/proxy"):
        check_live(connect=str(port), spawn=False)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    with pytest.raises(OutputError, match="needs a display"):
        check_live(connect=None, spawn=True)
    assert check_live(connect=None, spawn=False) is None


def test_cli_infer_connect_without_viewer_fails_before_writing(
    scene_bag: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out.mcap"
    port = _free_port()
    res = CliRunner().invoke(
        main,
        ["infer", str(scene_bag), "-o", str(out), "--labels", LABELS, "--connect", str(port)],
    )
    assert res.exit_code == 1, res.output
    assert "no Rerun viewer listens" in res.output and "Traceback" not in res.output
    assert not out.exists() and not list(tmp_path.iterdir())


# ---------------------------------------------------------------- streaming


def test_cli_infer_connect_delivers_every_frame(scene_bag: Path, tmp_path: Path) -> None:
    """Acceptance: infer --connect to a viewer started here; its copy holds every frame."""
    from afford_logs.io.mcap_in import list_channels

    out, rrd = tmp_path / "live.mcap", tmp_path / "live.rrd"
    with receiver(tmp_path / "viewer-copy.rrd") as viewer:
        args = ["infer", str(scene_bag), "-o", str(out), "--labels", LABELS, "--quiet"]
        args += ["--rrd", str(rrd), "--connect", f"127.0.0.1:{viewer.port}"]
        res = CliRunner().invoke(main, args)
        assert res.exit_code == 0, res.output
        assert f"streamed to the Rerun viewer at rerun+http://127.0.0.1:{viewer.port}/proxy" in (
            res.output
        )
        copy = viewer.stop()
    frames = next(c.count for c in list_channels(out) if c.topic == "/afford/points")
    assert frames == 3
    for entity in ("/world/objects/points", "/world/objects/boxes", "/world/camera/depth/image"):
        assert copy[entity]["frames"] == list(range(frames)), entity
    # the live copy and the .rrd written beside it hold the same frames and points
    saved = read_rrd(rrd)
    assert sorted(copy) == sorted(saved)
    live_ids = np.concatenate(
        [np.asarray(r) for r in copy["/world/objects/points"]["Points3D:class_ids"]]
    )
    file_ids = np.concatenate(
        [np.asarray(r) for r in saved["/world/objects/points"]["Points3D:class_ids"]]
    )
    assert live_ids.size > 0 and np.array_equal(live_ids, file_ids)
    (context,) = copy["/world"]["AnnotationContext:context"][0]
    labels = [c["class_description"]["info"]["label"] for c in context]
    assert labels == ["grasp", "contain", "pourable", "none"]


def test_cli_view_connect_delivers_every_frame(tmp_path: Path) -> None:
    src = write_infer_like(tmp_path / "run-afford.mcap", frames=4)
    with receiver(tmp_path / "viewer-copy.rrd") as viewer:
        res = CliRunner().invoke(main, ["view", str(src), "--connect", str(viewer.port)])
        assert res.exit_code == 0, res.output
        assert "sent 4 frames to the Rerun viewer" in res.output
        copy = viewer.stop()
    assert copy["/world/objects/points"]["frames"] == [0, 1, 2, 3]
    assert copy["/world/camera/color/image"]["frames"] == [0, 1, 2, 3]
    assert not list(tmp_path.glob("*.rrd.*"))  # nothing written beside the input
    res = CliRunner().invoke(main, ["view", str(src), "--connect", "--serve"])
    assert res.exit_code == 1 and "exactly one" in res.output


def test_spawn_streams_to_the_viewer_on_its_port(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """--spawn is Rerun's spawn: a viewer already listening on the port gets the stream."""
    from afford_logs.viz.logger import RerunLogger

    monkeypatch.setenv("DISPLAY", ":0")  # the viewer runs already: spawn opens no window
    points = np.random.default_rng(0).normal(size=(50, 3)).astype(np.float32)
    scores = np.tile(np.float32([0.9, 0.1]), (len(points), 1))
    pred = make_prediction(
        points=points, object_ids=np.ones(len(points), int), scores=scores, labels=["grasp", "none"]
    )
    with receiver(tmp_path / "viewer-copy.rrd") as viewer:
        with RerunLogger(["grasp", "none"], None, spawn=True, spawn_port=viewer.port) as logger:
            assert logger.url == f"rerun+http://127.0.0.1:{viewer.port}/proxy"
            for i in range(3):
                logger.start_frame(index=i, log_time_ns=i * 10**8)
                logger.log_prediction(pred)
        copy = viewer.stop()
    assert copy["/world/objects/points"]["frames"] == [0, 1, 2]


def test_viewer_that_goes_away_is_reported_after_the_outputs(
    scene_bag: Path, tmp_path: Path
) -> None:
    """The MCAP (what the run is for) is written; the broken live stream is an error after it."""
    from afford_logs.infer import infer_recording

    out = tmp_path / "out.mcap"
    with receiver(tmp_path / "viewer-copy.rrd") as viewer:
        with pytest.raises(
            OutputError, match=r"wrote .*out\.mcap, but the Rerun viewer at .* went away"
        ):
            infer_recording(
                src=scene_bag,
                dst=out,
                labels=LABELS,
                connect=str(viewer.port),
                progress=False,
                on_frame=lambda result: viewer.kill(),
            )
    assert out.is_file()
    from afford_logs.io.mcap_in import list_channels

    assert next(c.count for c in list_channels(out) if c.topic == "/afford/frame") == 3
