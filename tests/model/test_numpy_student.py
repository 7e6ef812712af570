"""The numpy runtime: checkpoints read without torch, and the student's forward pass in numpy
held to the torch model's outputs."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
import torch

from afford_logs.errors import CheckpointError, ConfigError
from afford_logs.geometry.neighbours import cloud_structure
from afford_logs.model.backbones import StudentConfig
from afford_logs.model.network import AffordanceNet, ModelConfig, save_checkpoint
from afford_logs.model.numpy_student import NumpyPredictor, load_numpy_predictor
from afford_logs.model.predictor import Predictor, default_checkpoint_path, load_predictor
from afford_logs.model.runtime import RUNTIME_ENV, load_inference_predictor
from afford_logs.model.torch_file import UnsupportedTorchFile, read_torch_file
from tests.model.small_nets import clouds

LABELS = ["grasp", "contain", "cut", "none"]


def _trained_like(net: AffordanceNet, seed: int) -> AffordanceNet:
    """``net`` with BatchNorm statistics and affine weights away from their initial values, so
    that every folding of them counts."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for mod in net.modules():
            if isinstance(mod, torch.nn.modules.batchnorm._BatchNorm):
                n = mod.num_features
                mod.running_mean.copy_(torch.randn(n, generator=gen) * 0.3)
                mod.running_var.copy_(torch.rand(n, generator=gen) * 2 + 0.2)
                mod.weight.copy_(torch.randn(n, generator=gen) * 0.5 + 1)
                mod.bias.copy_(torch.randn(n, generator=gen) * 0.2)
        net.head.logit_scale.fill_(9.0)
    return net.eval()


def _checkpoint(tmp_path: Path, aggregation: str, *, backbone: str = "student") -> Path:
    torch.manual_seed(3)
    if backbone == "student":
        cfg = ModelConfig(
            backbone="student",
            head="cosine",
            backbone_config=asdict(StudentConfig(out_dim=384, aggregation=aggregation)),
        )
    else:
        cfg = ModelConfig.default(backbone=backbone)
    net = _trained_like(AffordanceNet(cfg), seed=5)
    text = torch.randn(len(LABELS), 384, generator=torch.Generator().manual_seed(2))
    path = tmp_path / f"{backbone}-{aggregation}.pt"
    save_checkpoint(
        path,
        model=net,
        kind="affordance",
        config=asdict(cfg),
        labels=LABELS,
        text_encoder="minilm",
        label_embeddings=(LABELS, text),
    )
    return path


def test_reads_what_torch_load_reads(tmp_path: Path) -> None:
    """Tensors of every dtype, shared storages, views with an offset and strides, containers."""
    base = torch.arange(24, dtype=torch.float32).reshape(4, 6)
    obj = {
        "f32": base,
        "view": base[1:, ::2],  # offset and strides into base's storage
        "t": base.T,
        "f64": torch.linspace(0, 1, 5, dtype=torch.float64),
        "f16": torch.tensor([1.5, -2.0], dtype=torch.float16),
        "i64": torch.tensor(7),
        "i32": torch.tensor([1, 2], dtype=torch.int32),
        "u8": torch.tensor([0, 255], dtype=torch.uint8),
        "bool": torch.tensor([True, False]),
        "empty": torch.zeros(0, 3),
        "nested": [("a", 1, 2.5, None), {"k": torch.ones(2)}],
    }
    path = tmp_path / "x.pt"
    torch.save(obj, path)
    got = read_torch_file(path)
    assert set(got) == set(obj)
    for key in ("f32", "view", "t", "f64", "f16", "i64", "i32", "u8", "bool", "empty"):
        want = obj[key].numpy()
        assert got[key].dtype == want.dtype and got[key].shape == want.shape, key
        np.testing.assert_array_equal(got[key], want)
        assert got[key].flags.writeable
    assert got["nested"][0] == ("a", 1, 2.5, None)
    np.testing.assert_array_equal(got["nested"][1]["k"], np.ones(2, np.float32))
    # the shipped checkpoint: every weight as torch reads it
    shipped = default_checkpoint_path()
    want_ckpt = torch.load(shipped, weights_only=True)
    got_ckpt = read_torch_file(shipped)
    assert got_ckpt["config"] == want_ckpt["config"] and got_ckpt["labels"] == want_ckpt["labels"]
    for name, tensor in want_ckpt["model"].items():
        np.testing.assert_array_equal(got_ckpt["model"][name], tensor.numpy())


def test_refuses_anything_but_tensors_and_containers(tmp_path: Path) -> None:
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(UnsupportedTorchFile, match="zip"):
        read_torch_file(junk)
    module = tmp_path / "module.pt"
    torch.save(torch.nn.Linear(2, 2), module)  # a pickled class: torch.load's business only
    with pytest.raises(UnsupportedTorchFile, match="torch.nn.modules.linear.Linear"):
        read_torch_file(module)
    assert load_numpy_predictor(module)[0] is None
    assert load_numpy_predictor(junk)[0] is None
    with pytest.raises(CheckpointError, match="not a torch checkpoint"):  # torch's own error
        load_inference_predictor(junk)


@pytest.mark.parametrize("aggregation", ["max", "edge"])
def test_numpy_student_matches_torch(tmp_path: Path, aggregation: str) -> None:
    """The same probabilities to float rounding: structures given (as infer's geometry workers
    give them), computed here, and clouds in any order; the same labels on every point."""
    path = _checkpoint(tmp_path, aggregation)
    fast, ref = load_inference_predictor(path), load_predictor(path)
    assert isinstance(fast, NumpyPredictor) and isinstance(ref, Predictor)
    assert fast.neighbourhood_levels() == ref.neighbourhood_levels()
    np.testing.assert_allclose(fast.embed(LABELS), ref.embed(LABELS).numpy(), atol=0)
    sorted_pts = clouds(5, seed=11, fps_sorted=True)  # 5 clouds: two batches of MAX_BATCH
    structures = [cloud_structure(c, fast.neighbourhood_levels()) for c in sorted_pts]
    want = ref.predict(sorted_pts, LABELS, fps_sorted=True, structures=structures)
    assert want.std() > 0.05  # the probabilities are not all alike: the comparison has teeth
    for got in (
        fast.predict(sorted_pts, LABELS, fps_sorted=True, structures=structures),
        fast.predict(sorted_pts, LABELS, fps_sorted=True),
    ):
        assert got.shape == want.shape and got.dtype == np.float32
        np.testing.assert_allclose(got, want, atol=2e-5)
        assert (got.argmax(-1) == want.argmax(-1)).mean() > 0.999
    raw = clouds(2, n=1500, seed=4)  # not FPS-ordered, not 2048 points
    np.testing.assert_allclose(fast.predict(raw, LABELS), ref.predict(raw, LABELS), atol=2e-5)


def test_shipped_model_and_a_frame_of_crops_agree() -> None:
    """The shipped checkpoint through ``predict_points`` (sampling, normalising, mapping back):
    the same label on every point of the object."""
    fast, ref = load_inference_predictor(None), load_predictor(None)
    assert isinstance(fast, NumpyPredictor)
    rng = np.random.default_rng(8)
    points = (rng.normal(size=(9000, 3)) * [0.05, 0.09, 0.04] + [0.0, 0.1, 1.2]).astype(np.float32)
    a = fast.predict_points(points, LABELS, up=(0.0, -1.0, 0.0))
    b = ref.predict_points(points, LABELS, up=(0.0, -1.0, 0.0))
    np.testing.assert_allclose(a.scores, b.scores, atol=2e-5)
    assert (a.label_ids == b.label_ids).mean() > 0.999


def test_which_runtime_loads(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    student = _checkpoint(tmp_path, "max")
    assert load_inference_predictor(student).runtime == "numpy"
    assert load_inference_predictor(student, runtime="torch").runtime == "torch"
    monkeypatch.setenv(RUNTIME_ENV, "torch")
    assert load_inference_predictor(student).runtime == "torch"
    assert load_inference_predictor(student, runtime="numpy").runtime == "numpy"
    monkeypatch.delenv(RUNTIME_ENV)
    baseline = _checkpoint(tmp_path, "-", backbone="openad_pn2")
    assert load_inference_predictor(baseline).runtime == "torch"  # other backbones: torch
    with pytest.raises(CheckpointError, match="numpy runtime cannot run .*openad_pn2"):
        load_inference_predictor(baseline, runtime="numpy")
    with pytest.raises(ConfigError, match="CPU only"):
        load_inference_predictor(student, device="cuda", runtime="numpy")
    with pytest.raises(ConfigError, match="runtime 'onnx'"):
        load_inference_predictor(student, runtime="onnx")


def test_infer_runs_without_importing_torch(tmp_path: Path) -> None:
    """A process that runs infer on the shipped model, labels cached in it, never loads torch
    (1.5-2 s of start-up here); a label the checkpoint does not cache still works (the text
    encoder, on torch, encodes it)."""
    from afford_logs.data.scenes import synth_recording

    rec = tmp_path / "run.bag"
    synth_recording(rec, layout="realsense-ros1", frames=2, objects=1, seed=3, progress=False)
    code = (
        "import sys\n"
        "from afford_logs.infer import infer_recording\n"
        "s = infer_recording(src=sys.argv[1], dst=sys.argv[2], labels=sys.argv[3], progress=False)\n"
        "print(s.frames, 'torch' in sys.modules)\n"
    )
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    env.pop(RUNTIME_ENV, None)
    for labels, want in (("grasp, contain", "2 False"), ("hold it by the rim", "2 True")):
        out = subprocess.run(
            [sys.executable, "-c", code, str(rec), str(tmp_path / f"{len(labels)}.mcap"), labels],
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert out.returncode == 0, out.stderr
        assert out.stdout.strip().splitlines()[-1] == want


def test_infer_on_either_runtime_writes_the_same_predictions(tmp_path: Path) -> None:
    """``infer --runtime numpy`` and ``--runtime torch`` on a recording: the same messages, the
    same objects, the scores to float rounding and the same label on (nearly) every point."""
    import json

    from click.testing import CliRunner
    from mcap.reader import make_reader

    from afford_logs.cli.main import main
    from afford_logs.data.scenes import synth_recording
    from afford_logs.io.pointcloud2 import decode_pointcloud2

    rec = tmp_path / "run.bag"
    synth_recording(rec, layout="realsense-ros1", frames=2, objects=2, seed=9, progress=False)
    clouds_of: dict[str, list[np.ndarray]] = {}
    for runtime in ("numpy", "torch"):
        out = tmp_path / f"{runtime}.mcap"
        args = ["infer", str(rec), "-o", str(out), "--labels", "grasp, contain, cut"]
        res = CliRunner().invoke(main, [*args, "--runtime", runtime, "--json", "--quiet"])
        assert res.exit_code == 0, res.output
        assert json.loads(res.stdout)["runtime"] == runtime
        with out.open("rb") as f:
            msgs = [(ch.topic, bytes(m.data)) for _, ch, m in make_reader(f).iter_messages()]
        clouds_of[runtime] = [decode_pointcloud2(d)[0] for t, d in msgs if t == "/afford/points"]
    a, b = clouds_of["numpy"], clouds_of["torch"]
    assert len(a) == len(b) == 2
    for ca, cb in zip(a, b, strict=True):
        assert ca.dtype == cb.dtype and len(ca) == len(cb) > 1000
        assert (ca["object_id"] == cb["object_id"]).all()
        assert (ca["affordance_id"] == cb["affordance_id"]).mean() > 0.999
        for name in ca.dtype.names or ():
            if ca[name].dtype.kind == "f":
                np.testing.assert_allclose(ca[name], cb[name], atol=1e-4, err_msg=name)
