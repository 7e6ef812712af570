"""infer pipelined (reading, geometry and model on threads) writes what infer in turn writes."""

from __future__ import annotations

import json
import time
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
    """In turn, pipelined on threads, pipelined with the geometry in 1 and 2 worker processes
    (frames handed back in order, tracked here): the same objects, ids and labels."""
    b = tmp_path / "in_turn.mcap"
    sb = _run(small_bag, b, tiny_model, pipelined=False)
    digest_b, scores_b = output_digest(b)
    for processes in (0, 1, 2):
        a = tmp_path / f"pipelined{processes}.mcap"
        sa = _run(small_bag, a, tiny_model, pipelined=True, geometry_processes=processes)
        assert sa.frames == sb.frames == 4
        assert sa.objects_per_frame == sb.objects_per_frame and sum(sa.objects_per_frame) >= 8
        assert sa.dominant.keys() == sb.dominant.keys()  # the tracker's ids
        digest_a, scores_a = output_digest(a)
        # every message, points, object ids, labels per point; scores to float rounding
        assert digest_a == digest_b, processes
        for fa, fb in zip(scores_a, scores_b, strict=True):
            assert fa.keys() == fb.keys()
            for k in fa:
                np.testing.assert_allclose(fa[k], fb[k], rtol=1e-5, atol=1e-4)
        assert pipeline_threads() == []


def test_geometry_workers_hand_back_what_the_cropper_cuts(small_bag: Path) -> None:
    """A worker process cuts a frame as FrameCropper does here: the same rows (by pixel),
    samples, normalised points, map back; colour and ground truth do not travel."""
    from afford_logs.geometry.crops import FrameCropper
    from afford_logs.geometry.localize import LocalizeConfig
    from afford_logs.geometry.workers import geometry_pool
    from afford_logs.io.bags import open_recording

    with open_recording(small_bag) as rec:
        frames = list(rec.depth_frames())
    assert frames[0].ground_truth is not None
    cropper = FrameCropper()
    cut = list(geometry_pool(1).cut(iter(frames), config=LocalizeConfig(), num_points=2048))
    assert [f.index for f, _ in cut] == [f.index for f in frames]
    for (frame, geometry), want_frame in zip(cut, frames, strict=True):
        assert frame is want_frame  # the caller's frame, whole
        _, pixel_index, want = cropper.crops(want_frame)
        assert [c.id for c in geometry.crops] == [0] * len(want)  # tracked by the caller
        assert np.allclose(geometry.centroids, [c.points.mean(axis=0) for c in want])
        for got, crop in zip(geometry.crops, want, strict=True):
            assert (geometry.pixel_index[got.rows] == pixel_index[crop.rows]).all()
            assert (got.points == crop.points).all() and (got.sample == crop.sample).all()
            assert (got.normalised == crop.normalised).all() and (got.nearest == crop.nearest).all()
        assert set(geometry.timings) == {"deproject", "localize", "sample"}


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


def test_a_dead_geometry_worker_is_a_clear_error_and_the_next_run_starts_afresh(
    synth_bag: Callable[..., Path], tiny_model: Path, tmp_path: Path
) -> None:
    """A worker killed mid-run (as the kernel's OOM killer would): the run stops with an error
    that says so, no output; one found dead before a run is replaced, the run goes through."""
    import os
    import signal

    from afford_logs.errors import AffordLogsError
    from afford_logs.geometry.workers import geometry_pool

    killed: list[int] = []

    def kill_workers(_: object = None) -> None:
        if killed:  # once per run
            return
        pool = geometry_pool(1)
        killed.extend(pool.pids())
        for pid in killed:
            os.kill(pid, signal.SIGKILL)

    longer = synth_bag("pipe-long", frames=24, objects=2, seed=3, width=160, height=120)
    dst = tmp_path / "out.mcap"
    with pytest.raises(AffordLogsError, match="geometry worker process died"):
        _run(longer, dst, tiny_model, geometry_processes=1, on_frame=kill_workers)
    assert list(tmp_path.iterdir()) == [] and pipeline_threads() == []
    killed.clear()
    kill_workers()
    pool = geometry_pool.__globals__["_pools"][1]
    deadline = time.monotonic() + 30
    while not pool.broken:  # the kernel has it down
        assert time.monotonic() < deadline
        time.sleep(0.05)
    assert _run(longer, dst, tiny_model, geometry_processes=1).frames == 24
    assert geometry_pool(1) is not pool and not geometry_pool(1).broken


def test_the_model_s_neighbourhoods_cut_with_the_crops_are_its_own(
    small_bag: Path, tiny_model: Path
) -> None:
    """The worker computes the student's neighbourhoods of each crop; they are what the
    network computes itself, and the forward pass given them answers the same."""
    import torch

    from afford_logs.geometry.localize import LocalizeConfig
    from afford_logs.geometry.workers import geometry_pool
    from afford_logs.io.bags import open_recording
    from afford_logs.model.predictor import load_predictor

    predictor = load_predictor(tiny_model)
    levels = predictor.neighbourhood_levels()
    assert levels == ((512, 16), (128, 32))
    with open_recording(small_bag) as rec:
        frames = list(rec.depth_frames())[:2]
    cut = geometry_pool(1).cut(
        iter(frames), config=LocalizeConfig(), num_points=2048, levels=levels
    )
    crops = [c for _, geometry in cut for c in geometry.crops]
    assert len(crops) >= 4 and all(c.structure is not None for c in crops)
    own = predictor.net.backbone.structure_kdtree(
        torch.from_numpy(np.stack([c.normalised for c in crops]))
    )
    for k, tensor in own.items():
        assert np.array_equal(np.stack([c.structure[k] for c in crops]), tensor.numpy()), k
    batch = np.stack([c.normalised for c in crops])
    given = predictor.predict(
        batch, LABELS.split(", "), fps_sorted=True, structures=[c.structure for c in crops]
    )
    assert np.array_equal(given, predictor.predict(batch, LABELS.split(", "), fps_sorted=True))
    with pytest.raises(ValueError, match="fps_sorted"):
        predictor.predict(batch, ["grasp"], structures=[c.structure for c in crops])


def test_a_script_without_a_main_guard_runs_once(small_bag: Path, tmp_path: Path) -> None:
    """The geometry workers are spawned processes: they must not run the caller's script again
    (a script calling infer at its top level, no ``if __name__ == "__main__":``)."""
    import subprocess
    import sys

    script = tmp_path / "replay.py"
    script.write_text(
        "import sys\n"
        "from afford_logs.infer import infer_recording\n"
        "print('script body runs', flush=True)\n"
        "s = infer_recording(src=sys.argv[1], dst=sys.argv[2], labels='grasp', progress=False,"
        " geometry_processes=1)\n"
        "print('frames', s.frames, flush=True)\n"
    )
    out = subprocess.run(
        [sys.executable, str(script), str(small_bag), str(tmp_path / "out.mcap")],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines() == ["script body runs", "frames 4"]


def test_cli_geometry_workers_option_sets_the_pool(
    small_bag: Path, tiny_model: Path, tmp_path: Path
) -> None:
    """``--geometry-workers N`` cuts the frames in N worker processes (0: on threads), with the
    output of the default; a negative count is a usage error naming the option."""
    from click.testing import CliRunner

    from afford_logs.cli.main import main
    from afford_logs.geometry import workers

    digests = {}
    for n in ("0", "3"):
        workers.close_pools()
        out = tmp_path / f"w{n}.mcap"
        args = ["infer", str(small_bag), "-o", str(out), "--labels", LABELS, "--model"]
        res = CliRunner().invoke(main, [*args, str(tiny_model), "--geometry-workers", n, "--quiet"])
        assert res.exit_code == 0, res.output
        assert sorted(workers._pools) == ([] if n == "0" else [3]), workers._pools
        digests[n] = output_digest(out)[0]
    workers.close_pools()
    assert digests["0"] == digests["3"]
    bad = CliRunner().invoke(
        main, ["infer", str(small_bag), "-o", "x.mcap", "--geometry-workers", "-1"]
    )
    assert bad.exit_code == 2 and "--geometry-workers" in bad.output


class _ThreadHelpers:
    """FrameHelpers on a thread of this process, running ``help_frame`` with a predictor of its
    own as a batch worker does; ``failing``: the answers of every other frame are lost (what a
    helper process that died gives), so the run predicts those frames itself."""

    def __init__(self, model: Path, *, failing: bool = False) -> None:
        from concurrent.futures import ThreadPoolExecutor

        from afford_logs.model.runtime import load_inference_predictor

        self.pool = ThreadPoolExecutor(1)
        self.predictor = load_inference_predictor(model)
        self.failing = failing
        self.sent = self.taken = self.lost = 0
        self.held = 0

    def send(self, key: object, frame: object) -> object | None:
        from afford_logs.infer import help_frame

        if self.held >= 2:
            return None
        self.held += 1
        self.sent += 1
        return self.pool.submit(
            help_frame,
            key,
            frame,
            predictor=self.predictor,
            labels=("grasp", "contain", "cut", "none"),
        )

    def ready(self, ticket: object) -> bool:
        return ticket.done()  # type: ignore[attr-defined]

    def take(self, ticket: object) -> object | None:
        self.held -= 1
        answer = ticket.result()  # type: ignore[attr-defined]
        self.taken += 1
        if self.failing and self.taken % 2:
            self.lost += 1
            return None
        return answer


@pytest.mark.parametrize("failing", [False, True], ids=["helped", "helper-fails"])
def test_frames_helped_elsewhere_write_what_infer_writes(
    synth_bag: Callable[..., Path], tiny_model: Path, tmp_path: Path, failing: bool
) -> None:
    """In turn with helpers (frames cut and predicted on another thread, tracked here as they
    come back, in order; frames whose helper fails predicted here): infer's output, ids and
    all."""
    src = synth_bag("helped", frames=7, objects=3, seed=5, width=256, height=192)
    want = tmp_path / "alone.mcap"
    alone = _run(src, want, tiny_model, pipelined=False)
    helpers = _ThreadHelpers(tiny_model, failing=failing)
    got = tmp_path / "helped.mcap"
    helped = _run(src, got, tiny_model, pipelined=False, helpers=helpers)
    assert helped.frames == alone.frames == 7
    assert helped.objects_per_frame == alone.objects_per_frame
    assert helped.dominant.keys() == alone.dominant.keys()  # the tracker's ids
    assert 2 <= helpers.sent < 7 and helpers.taken == helpers.sent  # some here, some there
    assert helpers.lost == (helpers.sent + 1) // 2 if failing else helpers.lost == 0
    digest_a, scores_a = output_digest(got)
    digest_b, scores_b = output_digest(want)
    assert digest_a == digest_b
    for fa, fb in zip(scores_a, scores_b, strict=True):
        assert fa.keys() == fb.keys()
        for k in fa:
            np.testing.assert_allclose(fa[k], fb[k], rtol=1e-5, atol=1e-4)
