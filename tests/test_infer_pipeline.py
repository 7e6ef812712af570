"""infer pipelined (reading, geometry and model on threads) writes what infer in turn writes."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from test_output_digest import output_digest
from test_pipeline import pipeline_threads

from afford_logs.infer import infer_recording

LABELS = "grasp, contain, cut"


@pytest.fixture(scope="module")
def small_bag(synth_bag: Callable[..., Path]) -> Path:
    """4 frames of 256x192, 3 objects: several frames in flight at once."""
    return synth_bag("pipe", frames=4, objects=3, seed=2, width=256, height=192)


def _run(src: Path, dst: Path, model: Path, **kw: object) -> object:
    return infer_recording(src=src, dst=dst, labels=LABELS, model=model, progress=False, **kw)


def test_pipelined_and_in_turn_write_the_same_output(
    small_bag: Path,
    tiny_model: Path,
    tmp_path: Path,
) -> None:
    a, b = tmp_path / "pipelined.mcap", tmp_path / "in_turn.mcap"
    sa = _run(small_bag, a, tiny_model, pipelined=True)
    sb = _run(small_bag, b, tiny_model, pipelined=False)
    assert sa.frames == sb.frames == 4
    assert sa.objects_per_frame == sb.objects_per_frame and sum(sa.objects_per_frame) >= 8
    digest_a, scores_a = output_digest(a)
    digest_b, scores_b = output_digest(b)
    # every message, points, object ids, labels per point; scores to float rounding
    assert digest_a == digest_b
    for fa, fb in zip(scores_a, scores_b, strict=True):
        assert fa.keys() == fb.keys()
        for k in fa:
            np.testing.assert_allclose(fa[k], fb[k], rtol=1e-5, atol=1e-4)
    assert pipeline_threads() == []


def test_stride_and_max_frames_through_the_pipeline(
    small_bag: Path,
    tiny_model: Path,
    tmp_path: Path,
) -> None:
    seen: list[int] = []
    summary = _run(
        small_bag, tmp_path / "o.mcap", tiny_model, stride=2, max_frames=2,
        on_frame=lambda p: seen.append(p.frame_index),
    )  # fmt: skip
    assert summary.frames == 2 and seen == [0, 2]
    # every input message is still carried over
    assert summary.messages_out == summary.messages_in + 2 * 2


def test_an_interrupt_leaves_no_output_and_no_thread(
    small_bag: Path,
    tiny_model: Path,
    tmp_path: Path,
) -> None:
    """Ctrl-C lands in the main thread while the stages work ahead: all of it stops."""

    def press_ctrl_c(pred: object) -> None:
        raise KeyboardInterrupt

    dst = tmp_path / "out.mcap"
    with pytest.raises(KeyboardInterrupt):
        _run(small_bag, dst, tiny_model, on_frame=press_ctrl_c)
    assert list(tmp_path.iterdir()) == []  # neither the output nor its temporary file
    assert pipeline_threads() == []


def test_cli_localizer_option_picks_the_clustering(
    small_bag: Path,
    tiny_model: Path,
    tmp_path: Path,
) -> None:
    """``--localizer dbscan`` runs today's voxel + DBSCAN path; both find the 3 objects."""
    from click.testing import CliRunner

    from afford_logs.cli.main import main

    counts = {}
    for kind in ("image", "dbscan"):
        out = tmp_path / f"{kind}.mcap"
        args = ["infer", str(small_bag), "-o", str(out), "--labels", LABELS, "--model"]
        args += [str(tiny_model), "--localizer", kind, "--quiet", "--json"]
        res = CliRunner().invoke(main, args)
        assert res.exit_code == 0, res.output
        counts[kind] = json.loads(res.stdout)["objects_per_frame"]
    assert counts["image"] == counts["dbscan"] == [3, 3, 3, 3]
    bad = CliRunner().invoke(main, ["infer", str(small_bag), "-o", "x.mcap", "--localizer", "x"])
    assert bad.exit_code != 0 and "--localizer" in bad.output
