"""``afford-logs synth dataset`` and ``synth preview`` through click's CliRunner."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from afford_logs.cli.main import main
from afford_logs.data.datasets import load_split


def test_synth_dataset_writes_splits_and_prints_table(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    args = [
        "synth",
        "dataset",
        str(out),
        "--shapes",
        "12",
        "--seed",
        "2",
        "--points",
        "128",
        "--views",
        "2",
    ]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    assert "12 shapes (seed 2, task affordance)" in result.output
    assert "partial %" in result.output
    assert "seen from every side (--sides any)" in result.output  # the default
    rows = {
        line.split()[0]: line.split()[1:]
        for line in result.output.splitlines()
        if line and line.split()[0] in {"grasp", "none", "stab"}
    }
    assert set(rows) == {"grasp", "none", "stab"}
    arrays = load_split(out, split="train", task="partial")
    assert arrays.points.shape[1:] == (128, 3) and len(arrays.points) % 2 == 0
    none_share = float(np.mean(load_split(out, split="train").labels == 18))
    assert 0 < none_share < 1
    again = CliRunner().invoke(main, args)
    assert again.exit_code == 1 and "exists; pass --force" in again.output
    assert CliRunner().invoke(main, [*args, "--force"]).exit_code == 0


def test_synth_dataset_sides_front(tmp_path: Path) -> None:
    """--sides front is recorded in the summary and printed; an unknown value is a usage error."""
    import json

    args = ["synth", "dataset", str(tmp_path), "--shapes", "23", "--points", "128"]
    result = CliRunner().invoke(main, [*args, "--views", "4", "--sides", "front"])
    assert result.exit_code == 0, result.output
    assert "within 75 degrees of their front (--sides front)" in result.output
    assert json.loads((tmp_path / "synth_affordance.json").read_text())["sides"] == "front"
    bad = CliRunner().invoke(main, [*args, "--sides", "back", "--force"])
    assert bad.exit_code == 2 and "'back' is not one of 'front', 'any'" in bad.output


def test_synth_dataset_parts(tmp_path: Path) -> None:
    result = CliRunner().invoke(
        main,
        ["synth", "dataset", str(tmp_path), "--shapes", "6", "--task", "parts", "--points", "64"],
    )
    assert result.exit_code == 0, result.output
    assert "mug/handle" in result.output
    assert (tmp_path / "part_names.json").is_file()


def test_synth_preview_png(tmp_path: Path) -> None:
    png = tmp_path / "gallery.png"
    result = CliRunner().invoke(
        main,
        ["synth", "preview", str(png), "--categories", "mug,knife,earphone", "--points", "3000"],
    )
    assert result.exit_code == 0, result.output
    with Image.open(png) as im:
        assert im.format == "PNG" and im.width > 500 and im.height > 300
        pixels = np.asarray(im.convert("RGB"))
    assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 50  # a picture, not a blank page
    bad = CliRunner().invoke(
        main, ["synth", "preview", str(tmp_path / "x.png"), "--categories", "spaceship"]
    )
    assert bad.exit_code == 1 and "unknown or no categories" in bad.output
    exists = CliRunner().invoke(main, ["synth", "preview", str(png), "--categories", "mug"])
    assert exists.exit_code == 1 and "--force" in exists.output


@pytest.mark.parametrize("command", ["recording", "dataset"])
def test_synth_quiet_shows_no_progress_bar(tmp_path: Path, command: str) -> None:
    out = str(tmp_path / ("r.bag" if command == "recording" else "ds"))
    args = {
        "recording": ["synth", "recording", out, "--frames", "3", "--size", "64x48"],
        "dataset": ["synth", "dataset", out, "--shapes", "23", "--points", "64"],
    }[command]
    loud = CliRunner().invoke(main, args)
    quiet = CliRunner().invoke(main, [*args, "--force", "--quiet"])
    assert loud.exit_code == 0 and quiet.exit_code == 0, loud.output + quiet.output
    assert "%|" in loud.stderr and quiet.stderr == ""
    assert quiet.stdout.startswith("wrote") if command == "recording" else "grasp" in quiet.stdout
