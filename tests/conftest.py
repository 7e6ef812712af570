"""Shared fixtures: small, generated, fast."""

from __future__ import annotations

import os
import signal
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

# A test run started in the background of a shell without job control (`nohup make test &`,
# some CI runners) inherits SIGINT ignored, and so would every process the tests start: the
# Ctrl-C tests would then see their commands run to the end (exit 0, not 130). A handler here
# (not an ignore) is reset to the default in each child, which then gets its KeyboardInterrupt.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

REPO = Path(__file__).resolve().parents[1]
REAL_DIR = REPO.parent / "shared" / "data" / "realsense"
REAL_BAG = REAL_DIR / "sdk_v3_d435_depth_color_640x480.bag"


@pytest.fixture(scope="session")
def real_bag() -> Path:
    """The real RealSense SDK v3 recording; tests using it skip when it is absent."""
    if not REAL_BAG.is_file():
        pytest.skip(f"real recording not present ({REAL_BAG.name} under ../shared/data/realsense)")
    return REAL_BAG


@pytest.fixture(scope="session")
def synth_bag(tmp_path_factory: pytest.TempPathFactory) -> Callable[..., Path]:
    """Make a synthetic realsense-ros ROS 1 bag in a folder of its own.

    ``synth_bag(folder, name="scene.bag", **scene)``: ``scene`` goes to
    :func:`~afford_logs.data.scenes.synth_recording` (frames, objects, seed, width, height).
    """

    def make(folder: str, *, name: str = "scene.bag", **scene: Any) -> Path:
        from afford_logs.data.scenes import synth_recording

        path = tmp_path_factory.mktemp(folder) / name
        synth_recording(path, layout="realsense-ros1", progress=False, **scene)
        return path

    return make


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """30 shapes of 512 points, affordance and part tasks (21 train / 3 val / 6 test)."""
    from afford_logs.data.datasets import generate_dataset

    out = tmp_path_factory.mktemp("tiny")
    for task in ("affordance", "parts"):
        generate_dataset(out, shapes=30, seed=0, task=task, points=512, views=1, progress=False)
    return out


@pytest.fixture(scope="session")
def teacher_ckpt(tiny_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A teacher checkpoint trained for one step on :func:`tiny_data` (for KD plumbing)."""
    from afford_logs.train import TrainConfig, train

    out = tmp_path_factory.mktemp("teacher") / "teacher.pt"
    train(
        TrainConfig(mode="teacher", epochs=1, max_steps=1), data=tiny_data, out=out, progress=False
    )
    return out


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained affordance checkpoint (the default student): fast, for plumbing tests."""
    import dataclasses

    import torch

    from afford_logs.labels import AFFORDANCES
    from afford_logs.model.network import AffordanceNet, ModelConfig, save_checkpoint

    torch.manual_seed(0)
    cfg = ModelConfig.default()
    path = tmp_path_factory.mktemp("model") / "tiny.pt"
    save_checkpoint(
        path,
        model=AffordanceNet(cfg),
        kind="affordance",
        config=dataclasses.asdict(cfg),
        labels=AFFORDANCES,
        text_encoder="minilm",
    )
    return path
