"""``synth preview --model``: ground truth next to a model's prediction, per category."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from afford_logs.cli.main import main
from afford_logs.data.datasets import generate_dataset
from afford_logs.data.gallery import sample_category_clouds, shape_scores
from afford_logs.labels import AFFORDANCES
from afford_logs.predict import class_id_predictor
from afford_logs.train import TrainConfig, train


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    data = tmp_path_factory.mktemp("previewdata")
    generate_dataset(data, shapes=24, seed=3, points=256, views=1, progress=False)
    ck = data / "tiny.pt"
    train(TrainConfig(epochs=1, max_steps=1), data=data, out=ck, progress=False)
    return ck


def test_class_id_predictor_one_label_per_point(tiny_checkpoint: Path) -> None:
    clouds, truth = sample_category_clouds(seed=5, categories=("mug", "knife"), points=512)
    assert clouds.shape == (2, 512, 3) and truth.shape == (2, 512)
    assert np.abs(np.linalg.norm(clouds, axis=-1).max(axis=1) - 1).max() < 1e-4  # unit sphere
    for labels in ("seen", "synonyms"):
        ids = class_id_predictor(model=tiny_checkpoint, labels=labels)(clouds)
        assert ids.shape == (2, 512) and ids.dtype == np.int64
        assert ids.min() >= 0 and ids.max() < len(AFFORDANCES)


def test_shape_scores() -> None:
    truth = np.array([0, 0, 1, 1])
    assert shape_scores(truth, truth) == (1.0, 1.0)
    acc, miou = shape_scores(np.array([0, 0, 0, 1]), truth)
    assert acc == 0.75 and miou == pytest.approx((2 / 3 + 1 / 2) / 2)


def test_preview_with_model_draws_pairs(tiny_checkpoint: Path, tmp_path: Path) -> None:
    png = tmp_path / "pred.png"
    args = ["synth", "preview", str(png), "--categories", "mug,knife,bowl", "--seed", "9"]
    result = CliRunner().invoke(
        main, [*args, "--model", str(tiny_checkpoint), "--labels", "synonyms"]
    )
    assert result.exit_code == 0, result.output
    assert "point accuracy" in result.output and "3 shapes" in result.output
    with Image.open(png) as im:
        assert im.format == "PNG" and im.width > 2 * im.height  # three pairs in one row
        pixels = np.asarray(im.convert("RGB")).astype(np.int16)
    assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 30
    # six panels side by side (ground truth, prediction per shape), each with a drawn cloud
    band = pixels[int(0.25 * len(pixels)) : int(0.8 * len(pixels))]
    inked = np.abs(band - pixels[0, 0]).sum(axis=-1) > 60  # (rows, width) away from background
    slots = np.array_split(inked, 6, axis=1)
    assert all(slot.sum() > 200 for slot in slots), [int(slot.sum()) for slot in slots]
    again = CliRunner().invoke(main, [*args, "--model", "default"])
    assert again.exit_code == 1 and "--force" in again.output
    missing = CliRunner().invoke(main, [*args, "--force", "--model", str(tmp_path / "no.pt")])
    assert missing.exit_code == 1 and "no.pt" in missing.output
