"""Seeded fuzzing of afford-logs' readers and commands with damaged recordings.

Shared by ``tests/test_fuzzing.py`` (a few hundred cases over every reader, in ``make test``) and
``benchmarks/fuzz.py`` (thousands of cases through the commands, for long runs).

Six input kinds are built small (:func:`build_inputs`): a RealSense SDK bag (the real one
when it is there), a realsense-ros ROS 1 bag, rosbag2 ``.db3`` and ``.mcap`` files, a
``convert`` output and an ``infer`` output. A case mutates one of them the way files get
damaged (:func:`mutate`: cut short, bytes flipped, a length or count overwritten, a block
zeroed, the header or the tail hit) and hands it to a reader or a command. What may come out:
the reader's normal result or an :class:`AffordLogsError`; from a command, exit 0 with its
output in place, or a one-line ``error:`` and nothing under the output's name (no final file,
no ``*.partial``), the input unchanged either way.
"""

from __future__ import annotations

import hashlib
import random
import shutil
import signal
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

KINDS: tuple[str, ...] = (
    "sdk-bag",
    "realsense-ros1",
    "ros2-db3",
    "ros2-mcap",
    "convert-mcap",
    "infer-mcap",
)
COMMANDS: tuple[str, ...] = ("info", "convert", "infer", "export", "view")
MUTATIONS: tuple[str, ...] = ("truncate", "flip", "length", "zero", "head", "tail")
SUFFIX = {
    "sdk-bag": ".bag",
    "realsense-ros1": ".bag",
    "ros2-db3": ".db3",
    "ros2-mcap": ".mcap",
    "convert-mcap": ".mcap",
    "infer-mcap": ".mcap",
}
LABELS = "grasp, pour"


def build_inputs(
    folder: Path, *, real_bag: Path | None = None, width: int = 96, height: int = 72
) -> dict[str, Path]:
    """Write one small recording of each kind into ``folder``; return kind -> path.

    Synthetic 2-frame recordings of ``width`` x ``height`` with two objects; the SDK bag is
    ``real_bag`` when given (the real D435 recording), else a synthetic sdk-bag.
    """
    from afford_logs.convert import convert_recording
    from afford_logs.data.scenes import synth_recording
    from afford_logs.infer import infer_recording

    folder.mkdir(parents=True, exist_ok=True)

    def synth(name: str, layout: str) -> Path:
        path = folder / name
        synth_recording(
            path,
            layout=layout,
            frames=2,
            objects=2,
            seed=3,
            progress=False,
            width=width,
            height=height,
            force=True,
        )
        return path

    out = {}
    if real_bag is not None and real_bag.is_file():
        out["sdk-bag"] = folder / "sdk.bag"
        shutil.copyfile(real_bag, out["sdk-bag"])
    else:
        out["sdk-bag"] = synth("sdk.bag", "sdk-bag")
    out["realsense-ros1"] = synth("ros1.bag", "realsense-ros1")
    out["ros2-db3"] = synth("ros2.db3", "realsense-ros2")
    out["ros2-mcap"] = synth("ros2.mcap", "realsense-ros2")
    out["convert-mcap"] = folder / "convert.mcap"
    convert_recording(src=out["realsense-ros1"], dst=out["convert-mcap"], progress=False)
    out["infer-mcap"] = folder / "infer.mcap"
    infer_recording(src=out["realsense-ros1"], dst=out["infer-mcap"], labels=LABELS, progress=False)
    return out


def mutate(data: bytes, rng: random.Random, how: str) -> tuple[bytes, str]:
    """Return ``data`` damaged one way (``how`` in :data:`MUTATIONS`) and a description."""
    b = bytearray(data)
    n = len(b)
    if how == "truncate":
        cut = rng.randrange(n)
        return bytes(b[:cut]), f"cut at {cut} of {n}"
    if how == "flip":
        count = rng.randint(1, 50)
        for _ in range(count):
            b[rng.randrange(n)] = rng.randrange(256)
        return bytes(b), f"{count} random bytes"
    if how == "length":
        at = rng.randrange(n - 8)
        value = rng.choice(
            [b"\xff\xff\xff\x7f", b"\x00\x00\x00\x80", b"\xff\xff\xff\xff", b"\xff" * 8, b"\0" * 4]
        )
        b[at : at + len(value)] = value
        return bytes(b), f"{value.hex()} at {at}"
    if how == "zero":
        at, size = rng.randrange(n), rng.randint(64, 4096)
        b[at : at + size] = bytes(len(b[at : at + size]))
        return bytes(b), f"{size} zero bytes at {at}"
    window = min(n, 4096)
    count = rng.randint(1, 8)
    for _ in range(count):
        at = rng.randrange(window) if how == "head" else n - 1 - rng.randrange(window)
        b[at] = rng.randrange(256)
    return bytes(b), f"{count} bytes in the {how} 4 KiB"


@dataclass(frozen=True)
class Outcome:
    """How one case ended: ``ok`` (a result), ``clean`` (a one-line error) or a failure.

    Failures: ``traceback`` (an exception afford-logs did not map, or a multi-line error),
    ``partial`` (an output or a temporary file left under the output's name after an
    error), ``changed`` (the input was modified), ``hang`` (set by the benchmark's watchdog).
    """

    status: str
    detail: str = ""

    @property
    def failed(self) -> bool:
        return self.status not in ("ok", "clean")


def digest(path: Path) -> str:
    """SHA-256 of a file, or of a folder's files (names and contents)."""
    h = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def _unexpected(err: BaseException) -> Outcome:
    frames = traceback.extract_tb(err.__traceback__)
    where = next(
        (
            f"{f.filename.rsplit('afford_logs/', 1)[-1]}:{f.lineno}"
            for f in reversed(frames)
            if "afford_logs" in f.filename
        ),
        "?",
    )
    return Outcome("traceback", f"{type(err).__name__} at {where}: {str(err)[:200]}")


@contextmanager
def deadline(seconds: int, what: str = "") -> Iterator[None]:
    """Fail instead of hanging (a FIFO blocks ``open`` forever; a damaged count can loop)."""

    def fail(signum: int, frame: object) -> None:
        raise TimeoutError(f"{what + ': ' if what else ''}still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, fail)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def read_recording(path: Path) -> None:
    """Read ``path`` through ``open_recording``: ``info()``, every depth frame, every message."""
    from afford_logs.io.bags import open_recording

    with open_recording(path) as rec:
        rec.info()
        for _ in rec.depth_frames():
            pass
        for _ in rec.messages():
            pass


def read_everything(path: Path) -> None:
    """Run every reader afford-logs has over ``path``, to the last message.

    ``open_recording`` (layout, ``info()``, every depth frame, every message as ROS 2) and,
    for an .mcap, ``mcap_in`` (channels, metadata, every message decoded).
    """
    from afford_logs.io import mcap_in

    try:
        read_recording(path)
    finally:
        if path.suffix == ".mcap":
            mcap_in.list_channels(path)
            mcap_in.read_metadata(path)
            decode = {
                "sensor_msgs/msg/PointCloud2",
                "sensor_msgs/msg/Image",
                "sensor_msgs/msg/CameraInfo",
                "tf2_msgs/msg/TFMessage",
                "afford_logs/msg/AffordanceFrame",
            }
            for _ in mcap_in.read_messages(path, decode=decode):
                pass


def run_reader(reader: Callable[[Path], object], path: Path) -> Outcome:
    """Run one reader; an AffordLogsError is a clean end, anything else a failure."""
    from afford_logs.errors import AffordLogsError

    try:
        reader(path)
    except AffordLogsError as err:
        text = str(err)
        if "\n" in text.strip():
            return Outcome("traceback", f"multi-line error: {text[:200]}")
        return Outcome("clean", text[:200])
    except Exception as err:
        return _unexpected(err)
    return Outcome("ok")


def command_args(command: str, src: Path, out: Path) -> list[str]:
    """The command line of ``command`` on ``src``, writing under the folder ``out``."""
    if command == "info":
        return ["info", str(src)]
    if command == "convert":
        return ["convert", str(src), "-o", str(out / "out.mcap"), "--quiet"]
    if command == "infer":
        return ["infer", str(src), "-o", str(out / "out.mcap"), "--labels", LABELS, "--quiet"]
    if command == "export":
        return ["export", str(src), str(out / "export"), "--quiet"]
    if command == "view":
        return ["view", str(src), "--save", str(out / "out.rrd")]
    raise ValueError(f"unknown command {command}")


def run_command(command: str, src: Path, out: Path) -> Outcome:
    """Run one command in this process (click's runner) and judge how it ended."""
    from click.testing import CliRunner

    from afford_logs.cli.common import UNEXPECTED
    from afford_logs.cli.main import main

    out.mkdir(parents=True, exist_ok=True)
    before = digest(src)
    result = CliRunner().invoke(main, command_args(command, src, out))
    stderr = result.stderr
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        return _unexpected(result.exception)
    if digest(src) != before:
        return Outcome("changed", f"{command} modified its input")
    left = sorted(p.name for p in out.rglob("*"))
    if result.exit_code == 0:
        partial = [name for name in left if name.endswith(".partial")]
        if partial:
            return Outcome("partial", f"{command} succeeded but left {partial}")
        return Outcome("ok")
    # what is left on each line once progress bars (redrawn after "\r") are done with it
    lines = [line.rsplit("\r", 1)[-1].strip() for line in stderr.split("\n")]
    lines = [line for line in lines if line]
    errors = [line for line in lines if line.startswith("error")]
    if "Traceback" in stderr or len(errors) != 1 or lines[-1] != errors[0]:
        return Outcome("traceback", f"not one error line: {stderr.strip()[-300:]}")
    if lines[-1].startswith(UNEXPECTED):
        return Outcome("traceback", lines[-1][:300])
    if left:
        return Outcome("partial", f"{command} failed ({lines[-1][:120]}) and left {left}")
    return Outcome("clean", lines[-1][:200])


def write_case(
    inputs: dict[str, Path], folder: Path, rng: random.Random, *, kind: str, how: str
) -> tuple[Path, str]:
    """Write a mutated copy of ``inputs[kind]`` into ``folder``; return its path and description."""
    folder.mkdir(parents=True, exist_ok=True)
    data, what = mutate(inputs[kind].read_bytes(), rng, how)
    path = folder / f"case{SUFFIX[kind]}"
    path.write_bytes(data)
    return path, f"{kind} {how} ({what})"
