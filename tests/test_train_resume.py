"""Resumable, distributed and cached training: the same weights by every route."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from afford_logs.data.datasets import load_split
from afford_logs.errors import CheckpointError, ConfigError
from afford_logs.model.network import read_checkpoint
from afford_logs.train import TrainConfig, Trainer, train


@pytest.fixture(scope="module")
def data(tiny_data: Path) -> Path:
    return tiny_data


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return read_checkpoint(path)["model"]


def _state_weights(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, weights_only=False)["objective"]


def test_resumed_run_reaches_the_weights_of_an_uninterrupted_one(
    data: Path, teacher_ckpt: Path, tmp_path: Path
) -> None:
    """KD + TPC + augmentation: every source of randomness is restored or keyed."""
    cfg = TrainConfig(mode="student", epochs=2, head="tpc", batch=8)
    whole = tmp_path / "whole.pt"
    train(cfg, data=data, out=whole, teacher=teacher_ckpt, progress=False)
    part = tmp_path / "part.pt"
    log = tmp_path / "part.jsonl"
    first = TrainConfig(**{**cfg.__dict__, "epochs": 1})
    train(first, data=data, out=part, teacher=teacher_ckpt, log=log, progress=False)
    summary = train(
        cfg, data=data, out=part, teacher=teacher_ckpt, log=log, progress=False, resume=True
    )
    assert summary["epochs_run"] == 2
    a, b = (
        _state_weights(whole.with_name("whole.last.pt")),
        _state_weights(part.with_name("part.last.pt")),
    )
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key
    rows = [json.loads(line) for line in log.read_text().splitlines()]
    assert [r["epoch"] for r in rows] == [1, 2]  # the log continues, not restarts


def test_resume_refuses_other_options_and_missing_state(data: Path, tmp_path: Path) -> None:
    out = tmp_path / "s.pt"
    train(TrainConfig(epochs=1, max_steps=1), data=data, out=out, progress=False)
    with pytest.raises(ConfigError, match="lr=0.001"):
        train(TrainConfig(epochs=2, lr=5e-4), data=data, out=out, progress=False, resume=True)
    with pytest.raises(CheckpointError, match="no training state"):
        train(
            TrainConfig(epochs=2), data=data, out=tmp_path / "other.pt", progress=False, resume=True
        )


def test_patience_stops_a_run_that_no_longer_improves(data: Path, tmp_path: Path) -> None:
    cfg = TrainConfig(epochs=30, patience=1, lr=1e-9, batch=16)  # lr ~0: val never improves
    summary = train(cfg, data=data, out=tmp_path / "p.pt", progress=False)
    assert summary["epochs_run"] == 2


def test_cache_is_built_once_and_reused(data: Path, tmp_path: Path) -> None:
    cfg = TrainConfig(epochs=1, max_steps=1)
    train(cfg, data=data, out=tmp_path / "a.pt", progress=False)
    entries = sorted(p.name for p in (data / ".afford-cache").iterdir())
    assert any(e.startswith("structure-") for e in entries) and any(
        e.startswith("fps-") for e in entries
    )
    mtimes = {p: p.stat().st_mtime_ns for p in (data / ".afford-cache").rglob("*.npy")}
    train(cfg, data=data, out=tmp_path / "b.pt", progress=False)
    assert {p: p.stat().st_mtime_ns for p in (data / ".afford-cache").rglob("*.npy")} == mtimes


def test_cached_and_uncached_training_give_the_same_weights(data: Path, tmp_path: Path) -> None:
    cfg = TrainConfig(epochs=1, max_steps=2, batch=8)
    train(cfg, data=data, out=tmp_path / "c.pt", progress=False)
    train(
        TrainConfig(**{**cfg.__dict__, "cache": False}),
        data=data,
        out=tmp_path / "u.pt",
        progress=False,
    )
    a, b = _weights(tmp_path / "c.pt"), _weights(tmp_path / "u.pt")
    for key in a:
        torch.testing.assert_close(a[key], b[key], rtol=1e-4, atol=1e-5)


def test_two_processes_train_the_weights_of_one(data: Path, tmp_path: Path) -> None:
    """torchrun, gloo on the CPU: the batch split over 2 ranks, 3 steps."""
    # 3 batches of 4 stay clear of the end of the epoch, where DistributedSampler pads
    assert len(load_split(data, split="train", task="full").points) >= 12
    args = ["student", "--data", str(data), "--epochs", "3", "--max-steps", "3", "--batch", "4"]
    # TMPDIR: torchrun's own folder (torchelastic_*) goes under the test's, not the system's
    env = {**os.environ, "OMP_NUM_THREADS": "1", "TMPDIR": str(tmp_path)}
    one, two = tmp_path / "one.pt", tmp_path / "two.pt"
    run = [sys.executable, "-m", "afford_logs.train", *args, "--out", str(one)]
    subprocess.run(run, check=True, env=env, capture_output=True)
    dist_run = [
        sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
        "-m", "afford_logs.train", *args, "--out", str(two),
    ]  # fmt: skip
    done = subprocess.run(dist_run, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.count("wrote ") == 1  # rank 0 speaks for the run
    trainer = Trainer(
        TrainConfig(batch=4),
        data=data,
        out=tmp_path / "init.pt",
        teacher=None,
        clip_checkpoint=None,
        log=None,
        progress=False,
        resume=False,
    )
    trainer.load_data()
    trainer.build_model()  # the same seeds and order of construction as the runs
    init = trainer.objective.state_dict()
    a, b = (
        _state_weights(one.with_name("one.last.pt")),
        _state_weights(two.with_name("two.last.pt")),
    )
    keys = [k for k in a if a[k].is_floating_point() and not k.endswith("running_var")]
    moved = sum(float((a[k] - init[k]).norm() ** 2) for k in keys) ** 0.5
    apart = sum(float((a[k] - b[k]).norm() ** 2) for k in keys) ** 0.5
    assert moved > 1e-3  # the runs did train
    # Adam turns float noise on a near-zero gradient into a full step, so a few weights may
    # differ by a learning rate; a wrong gradient (half a batch, unsynchronised BatchNorm)
    # puts the runs as far apart as they moved
    # (measured: 0.006-0.015 of the distance moved; 0.43 with BatchNorm left unsynchronised)
    assert apart < 0.05 * moved, (apart, moved)


def test_init_starts_from_a_checkpoint_and_refuses_one_that_does_not_fit(
    data: Path, teacher_ckpt: Path, tmp_path: Path
) -> None:
    """--init: the run's first weights are the checkpoint's (fine-tuning the shipped model)."""
    from afford_logs.model.predictor import default_checkpoint_path
    from afford_logs.model.structure import file_digest

    shipped = default_checkpoint_path()
    trainer = Trainer(
        TrainConfig(epochs=1),
        data=data,
        out=tmp_path / "t.pt",
        teacher=None,
        clip_checkpoint=None,
        log=None,
        progress=False,
        resume=False,
        init=shipped,
    )
    trainer.load_data()
    trainer.build_model()
    trainer.init_weights()
    want = _weights(shipped)
    got = trainer.net.state_dict()
    assert want.keys() == got.keys()
    for key in want:
        assert torch.equal(want[key], got[key]), key

    # a whole run: one step at a negligible rate stays at the shipped weights, a run from
    # scratch does not; the checkpoint says where it started
    cfg = TrainConfig(epochs=1, max_steps=1, lr=1e-12)
    tuned = tmp_path / "tuned.pt"
    train(cfg, data=data, out=tuned, init=shipped, progress=False)
    scratch = tmp_path / "scratch.pt"
    train(cfg, data=data, out=scratch, progress=False)
    names = {n for n, _ in trainer.net.named_parameters()}
    for path, near in ((tuned, True), (scratch, False)):
        w = _weights(path)
        gap = max(float((w[n] - want[n]).abs().max()) for n in names)
        assert (gap < 1e-6) is near, (path.name, gap)
    meta = read_checkpoint(tuned)["meta"]
    parent = read_checkpoint(shipped)["meta"]
    assert meta["init"]["checkpoint"] == shipped.name
    assert meta["init"]["sha256"] == file_digest(shipped)
    assert meta["init"]["train"] == parent["train"] and meta["init"]["steps"] == parent["steps"]

    with pytest.raises(ConfigError, match="teacher checkpoint, but `train student`"):
        train(cfg, data=data, out=tmp_path / "a.pt", init=teacher_ckpt, progress=False)
    with pytest.raises(ConfigError, match=r"differs from this run's in head \(head='cosine'\)"):
        train(
            TrainConfig(epochs=1, max_steps=1, head="tpc"),
            data=data,
            out=tmp_path / "b.pt",
            init=shipped,
            progress=False,
        )
    assert not (tmp_path / "a.pt").exists() and not (tmp_path / "b.pt").exists()


def test_train_cli_init_shipped_and_a_missing_init(data: Path, tmp_path: Path) -> None:
    from click.testing import CliRunner

    from afford_logs.cli.main import main
    from afford_logs.model.predictor import default_checkpoint_path

    base = ["train", "student", "--data", str(data), "--max-steps", "1", "--epochs", "1"]
    out = tmp_path / "mine.pt"
    res = CliRunner().invoke(main, [*base, "--out", str(out), "--init", "shipped"])
    assert res.exit_code == 0, res.output
    assert read_checkpoint(out)["meta"]["init"]["checkpoint"] == default_checkpoint_path().name
    missing = tmp_path / "nope.pt"
    res = CliRunner().invoke(main, [*base, "--out", str(tmp_path / "x.pt"), "--init", str(missing)])
    assert res.exit_code != 0
    assert res.exception is None or isinstance(res.exception, SystemExit)
    assert f"checkpoint {missing} not found" in res.stderr
    assert "Traceback" not in res.output
