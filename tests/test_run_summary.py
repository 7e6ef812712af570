"""``--json`` on convert, infer and export: one object on stdout, the keys docs/json.md lists,
numbers that agree with the files written."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from afford_logs.cli.main import main
from afford_logs.run_summary import RUN_KEYS

REPO = Path(__file__).resolve().parents[1]
LABELS = "grasp, contain, cut"


def documented_keys() -> tuple[list[str], dict[str, list[str]]]:
    """Return (shared keys, command -> its own keys) from the tables of docs/json.md."""
    text = (REPO / "docs" / "json.md").read_text()
    shared = re.findall(r"^\| `(\w+)` \|", text, flags=re.M)
    own: dict[str, list[str]] = {}
    for command, key in re.findall(r"^\| (convert|infer|export) \| `(\w+)` \|", text, flags=re.M):
        own.setdefault(command, []).append(key)
    return shared, own


@pytest.fixture(scope="module")
def scene_bag(synth_bag: Callable[..., Path]) -> Path:
    return synth_bag("json", frames=2, objects=3, seed=1)


def _input_messages(path: Path) -> int:
    from afford_logs.io.bags import open_recording

    with open_recording(path) as rec:
        return sum(t.count for t in rec.topics)


def _mcap_counts(path: Path) -> dict[str, int]:
    from afford_logs.io.mcap_in import list_channels

    return {c.topic: c.count for c in list_channels(path)}


def _check_shared(summary: dict[str, Any], command: str) -> None:
    shared, own = documented_keys()
    assert shared == list(RUN_KEYS), "docs/json.md and run_summary.RUN_KEYS list different keys"
    assert list(summary) == [*RUN_KEYS, *own[command]]
    assert summary["command"] == command
    assert summary["fps"] == pytest.approx(summary["frames"] / summary["wall_s"])
    assert all(isinstance(v, float) and v >= 0 for v in summary["median_ms"].values())
    for path in summary["outputs"].values():
        assert Path(path).exists(), path


def test_documented_keys_are_the_shared_ones() -> None:
    shared, own = documented_keys()
    assert shared == list(RUN_KEYS)
    assert set(own) == {"convert", "infer", "export"}


def test_convert_json(scene_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "scene.mcap"
    res = CliRunner().invoke(main, ["convert", str(scene_bag), "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)  # stdout holds the object alone
    assert "wrote " in res.stderr  # the human summary moved to stderr
    _check_shared(summary, "convert")
    counts = _mcap_counts(out)
    assert summary["outputs"] == {"mcap": str(out)}
    assert summary["frames"] == counts["/camera/depth/points"] == 2
    assert summary["messages_out"] == sum(counts.values())
    assert summary["messages_in"] == _input_messages(scene_bag)
    assert summary["objects_per_frame"] is None and summary["labels"] == []
    assert list(summary["median_ms"]) == ["cloud"]
    assert summary["points_topics"] == ["/camera/depth/points"]


def test_infer_json_in_its_own_process(scene_bag: Path, tmp_path: Path) -> None:
    """A real process: nothing but the object reaches stdout (progress, model and library
    messages included), with the shipped model."""
    from afford_logs.io.afford_msgs import FRAME_MSGTYPE, FRAME_TOPIC
    from afford_logs.io.mcap_in import read_messages

    out = tmp_path / "scene-afford.mcap"
    proc = subprocess.run(
        [sys.executable, "-m", "afford_logs.cli.main", "infer", str(scene_bag), "-o", str(out)]
        + ["--labels", LABELS, "--json"],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "RERUN_ANALYTICS": "0"},
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads(proc.stdout)
    assert proc.stdout.count("\n") == 1  # one line: one object
    _check_shared(summary, "infer")
    counts = _mcap_counts(out)
    # the decoded /afford/frame messages (each lists its objects)
    frames = [m.msg for m in read_messages(out, decode={FRAME_MSGTYPE}, topics=[FRAME_TOPIC])]
    assert summary["frames"] == len(frames) == 2
    assert summary["objects_per_frame"] == [len(f.objects) for f in frames]
    assert summary["messages_out"] == sum(counts.values())
    assert summary["messages_in"] == _input_messages(scene_bag)
    assert summary["labels"] == ["grasp", "contain", "cut", "none"]
    assert list(summary["median_ms"]) == ["deproject", "localize", "sample", "model", "write"]
    ids = {str(o.id) for f in frames for o in f.objects}
    assert set(summary["objects"]) == ids
    assert all(v["label"] in summary["labels"] for v in summary["objects"].values())
    assert summary["runtime"] == "numpy"  # the shipped student, labels cached in it


def test_export_json(scene_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "crops"
    res = CliRunner().invoke(main, ["export", str(scene_bag), str(out), "--json", "--quiet"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    _check_shared(summary, "export")
    index = json.loads((out / "export_index.json").read_text())["views"]
    assert summary["frames"] == 2 and len(summary["objects_per_frame"]) == 2
    assert summary["views"] == len(index) == sum(summary["objects_per_frame"])
    assert summary["records"] == len({v["shape_id"] for v in index})
    assert summary["messages_in"] is None and summary["messages_out"] is None
    assert list(summary["median_ms"]) == ["deproject", "localize", "sample"]


def test_json_error_is_on_stderr_only(scene_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "x.mcap"
    out.write_bytes(b"keep")
    res = CliRunner().invoke(main, ["convert", str(scene_bag), "-o", str(out), "--json"])
    assert res.exit_code == 1
    assert res.stdout == "" and res.stderr.startswith("error: ") and "exists" in res.stderr
