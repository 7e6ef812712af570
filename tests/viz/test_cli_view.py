"""`afford-logs view` through click's CliRunner."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner
from test_view import write_convert_like

from afford_logs.cli.main import main


def test_cli_view_save_and_errors(tmp_path: Path) -> None:
    from viz_rrd_helpers import read_rrd

    src = write_convert_like(tmp_path / "run.mcap", frames=2)
    runner = CliRunner()
    res = runner.invoke(main, ["view", str(src), "--save", str(tmp_path / "out.rrd")])
    assert res.exit_code == 0, res.output
    assert "2 frames" in res.output and "rerun " in res.output
    assert read_rrd(tmp_path / "out.rrd")["/world/cloud"]["frames"] == [0, 1]

    # default output next to the input; a second run refuses to overwrite it without --force
    res = runner.invoke(main, ["view", str(src), "--max-frames", "1"])
    assert res.exit_code == 0, res.output
    assert read_rrd(tmp_path / "run.rrd")["/world/cloud"]["frames"] == [0]
    res = runner.invoke(main, ["view", str(src)])
    assert res.exit_code == 1 and "exists" in res.output and "Traceback" not in res.output

    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x00" * 64)
    res = runner.invoke(main, ["view", str(bad), "--save", str(tmp_path / "x.rrd")])
    assert res.exit_code == 1
    assert "not an MCAP file" in res.output and "Traceback" not in res.output

    res = runner.invoke(main, ["view", "--help"])
    assert res.exit_code == 0 and "--serve" in res.output and "127.0.0.1" in res.output
