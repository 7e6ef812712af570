"""Memory is bounded in the length of a recording for every command that reads one.

Each command runs in this process on a 30-frame and a 300-frame recording (same scene, small
frames). Two measures per run: the process's peak RSS (``VmHWM``, reset through
``/proc/self/clear_refs`` before the run), which must stay within 1.25x; and the peak of
Python and numpy allocations made during the run (``tracemalloc``), which may grow by a small
slack only and sees what the process's large baseline (torch, open3d) hides: before issue 16,
eval-recording kept every frame's points (12 KB a frame here) and export every view and index
entry (60 KB a frame); both tests failed on that code.
"""

from __future__ import annotations

import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.slow

SHORT, LONG = 30, 300
RSS_RATIO = 1.25
#: allocations that differ between the runs whatever the length: the commands that read the
#: bag hold rosbags' index of it (about 2 MB more for 300 frames than for 30 here); view and
#: eval-recording read infer's MCAP chunk by chunk and hold no index. Before issue 16,
#: eval-recording's allocations grew by 3.4 MB (12 KB a frame of this small scene).
TRACED_SLACK = {"view": 1 << 20, "eval-recording": 1 << 20}
BAG_TRACED_SLACK = 4 << 20


def _hwm_kib() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    raise AssertionError("no VmHWM in /proc/self/status")


def _peaks(run: Callable[[], object]) -> tuple[int, int]:
    """(peak RSS KiB, peak traced bytes) of ``run()``."""
    Path("/proc/self/clear_refs").write_text("5")  # resets VmHWM to the current RSS
    tracemalloc.start()
    try:
        run()
        traced = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return _hwm_kib(), traced


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> dict[int, dict[str, Any]]:
    """Per length: the synthetic recording (``bag``), its infer output (``infer``), and the
    peaks of that infer run (``infer_peaks``: the infer test's measure, not run twice)."""
    import afford_logs.convert
    import afford_logs.evaluate_recording
    import afford_logs.export
    import afford_logs.viz.view  # noqa: F401  (imports outside the measured runs)
    from afford_logs.data.scenes import synth_recording
    from afford_logs.infer import infer_recording
    from afford_logs.model.predictor import load_predictor

    if not Path("/proc/self/clear_refs").exists():
        pytest.skip("needs Linux /proc to measure peak memory per run")
    folder = tmp_path_factory.mktemp("memory")
    predictor = load_predictor(None)
    out: dict[int, dict[str, Any]] = {}
    for frames in (SHORT, LONG):
        bag = folder / f"r{frames}.bag"
        synth_recording(
            bag, layout="realsense-ros1", frames=frames, objects=1, seed=4, progress=False,
            width=96, height=72,  # the object is found in ~90 % of the frames (at 64x48: 10 %)
        )  # fmt: skip
        mcap = folder / f"i{frames}.mcap"
        peaks = _peaks(
            lambda bag=bag, mcap=mcap: infer_recording(
                src=bag, dst=mcap, labels="grasp, pour", progress=False, predictor=predictor
            )
        )
        out[frames] = {"bag": bag, "infer": mcap, "infer_peaks": peaks}
    return out


def _command(name: str, rec: dict[str, Any], out: Path) -> Callable[[], object]:
    if name == "convert":
        from afford_logs.convert import convert_recording

        return lambda: convert_recording(src=rec["bag"], dst=out / "c.mcap", progress=False)
    if name == "view":
        from afford_logs.viz.view import view_recording

        return lambda: view_recording(src=rec["infer"], save=out / "v.rrd", progress=False)
    if name == "export":
        from afford_logs.export import export_recording

        return lambda: export_recording(src=rec["bag"], out_dir=out / "e", progress=False)
    from afford_logs.evaluate_recording import evaluate_recording

    return lambda: evaluate_recording(src=rec["infer"])


@pytest.mark.parametrize("name", ["convert", "infer", "view", "export", "eval-recording"])
def test_memory_does_not_grow_with_the_recording(
    recordings: dict[int, dict[str, Any]], tmp_path: Path, name: str
) -> None:
    peaks = {}
    for frames in (SHORT, LONG):
        if name == "infer":
            peaks[frames] = recordings[frames]["infer_peaks"]
            continue
        out = tmp_path / f"run{frames}"
        out.mkdir()
        peaks[frames] = _peaks(_command(name, recordings[frames], out))
    (rss_short, traced_short), (rss_long, traced_long) = peaks[SHORT], peaks[LONG]
    assert rss_long <= RSS_RATIO * rss_short, f"{name}: peak RSS {rss_short} -> {rss_long} KiB"
    slack = TRACED_SLACK.get(name, BAG_TRACED_SLACK)
    assert traced_long - traced_short <= slack, (
        f"{name}: allocations peaked at {traced_short >> 10} KiB for {SHORT} frames, "
        f"{traced_long >> 10} KiB for {LONG}"
    )
