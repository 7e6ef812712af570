"""Training: loss goes down, checkpoints and logs are written, KD leaves the teacher alone,
held-out labels never reach the loss."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from afford_logs.data.datasets import load_split
from afford_logs.errors import ConfigError
from afford_logs.evaluate import evaluate_checkpoint
from afford_logs.labels import AFFORDANCES, HELD_OUT_IDS, IGNORE_INDEX, NONE_ID, SEEN, SYNONYMS
from afford_logs.model.distill import Distiller, anchor_neighbours, point_loss, teacher_targets
from afford_logs.model.network import (
    AffordanceNet,
    ModelConfig,
    load_teacher,
    read_checkpoint,
    torch_device,
)
from afford_logs.model.structure import prepare_split
from afford_logs.model.text import get_text_encoder
from afford_logs.train import TrainConfig, check_config, seen_targets, train

SAVED_TRAIN_KEYS = (
    "mode epochs batch lr weight_decay step_epochs gamma task backbone head kd text_encoder "
    "device seed max_steps w_att w_geo augment cache att_points patience teacher_arch"
).split()


@pytest.mark.parametrize(
    ("cfg", "teacher", "message"),
    [
        (TrainConfig(mode="finetune"), None, "unknown training mode 'finetune'"),
        (TrainConfig(mode="baseline", head="tpc"), None, "the baseline is OpenAD"),
        (TrainConfig(mode="baseline", kd=True), "t.pt", "the baseline is OpenAD"),
        (TrainConfig(mode="teacher"), "t.pt", "--kd applies to `train student` only"),
        (TrainConfig(mode="student", kd=True), None, "--kd needs --teacher CKPT"),
        (TrainConfig(batch=1), None, "--batch 1: must be at least 2"),
        (TrainConfig(max_steps=0), None, "--max-steps 0: must be at least 1"),
    ],
)
def test_check_config_refuses_clashing_options(
    cfg: TrainConfig, teacher: str | None, message: str
) -> None:
    with pytest.raises(ConfigError, match=re.escape(message)):
        check_config(cfg, teacher=teacher)


def test_check_config_fills_the_mode_defaults() -> None:
    assert check_config(TrainConfig(mode="baseline"), teacher="t.pt").backbone == "openad_pn2"
    assert check_config(TrainConfig(mode="baseline"), teacher="t.pt").kd is False
    assert check_config(TrainConfig(mode="teacher")).backbone == "teacher"
    student = check_config(TrainConfig(mode="student"), teacher="t.pt")
    assert student.kd is True and student.backbone == "student"
    assert check_config(TrainConfig(kd=False), teacher="t.pt").kd is False
    assert check_config(TrainConfig(backbone="openkd_student")).backbone == "openkd_student"


def test_torch_device_refuses_what_the_machine_lacks() -> None:
    assert torch_device("cpu") == torch.device("cpu")
    with pytest.raises(ConfigError, match="--device abacus: not a torch device"):
        torch_device("abacus")
    if not torch.cuda.is_available():
        with pytest.raises(ConfigError, match="--device cuda:1: no CUDA device available"):
            torch_device("cuda:1")


def test_seen_targets_ignore_held_out_and_keep_none() -> None:
    labels = np.arange(len(AFFORDANCES))
    t = seen_targets(labels)
    assert (t[list(HELD_OUT_IDS)] == IGNORE_INDEX).all()
    assert t[NONE_ID] == SEEN.index("none")
    kept = [i for i in range(len(AFFORDANCES)) if i not in HELD_OUT_IDS]
    assert [SEEN[j] for j in t[kept]] == [AFFORDANCES[i] for i in kept]


def test_point_loss_ignores_held_out_points() -> None:
    torch.manual_seed(0)
    log_probs = torch.log_softmax(torch.randn(1, 6, 4), dim=-1)
    target = torch.tensor([[0, 1, IGNORE_INDEX, 3, IGNORE_INDEX, 2]])
    other = log_probs.clone()
    other[0, 2] = torch.log_softmax(torch.randn(4), dim=-1)  # change an ignored point only
    weight = torch.tensor([1.0, 2.0, 0.5, 1.5])
    assert torch.allclose(point_loss(log_probs, target, weight), point_loss(other, target, weight))


def test_loss_decreases_over_a_few_steps(tiny_data: Path) -> None:
    split = load_split(tiny_data, split="train", task="full")
    net = AffordanceNet(ModelConfig.default(backbone="student", dim=384)).train()
    data = prepare_split(
        split.points[:4], seen_targets(split.labels[:4]), net=net.backbone, root=None
    )
    text = get_text_encoder("minilm").encode(list(SEEN))
    opt = torch.optim.Adam(net.parameters(), lr=5e-3)
    xyz, target = torch.from_numpy(data.points), torch.from_numpy(data.targets)
    losses = []
    for _ in range(6):
        loss = point_loss(net(xyz, text, fps_sorted=True)[0], target)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.8 * losses[0], losses


def test_train_student_writes_checkpoint_and_log(tiny_data: Path, tmp_path: Path) -> None:
    out, log = tmp_path / "s.pt", tmp_path / "log.jsonl"
    cfg = TrainConfig(mode="student", epochs=2, max_steps=2)
    summary = train(cfg, data=tiny_data, out=out, log=log, progress=False)
    assert summary["steps"] == 2 and out.is_file()
    ck = read_checkpoint(out)
    assert ck["kind"] == "affordance" and ck["labels"] == list(SEEN)
    assert ck["text_encoder"] == "minilm" and ck["config"]["backbone"] == "student"
    cached = ck["label_embeddings"]["labels"]
    assert set(AFFORDANCES) | set(SYNONYMS) <= set(cached)
    assert ck["label_embeddings"]["embeddings"].shape == (len(cached), 384)
    # meta["train"] keeps the keys older checkpoints and docs/results logs were written with
    assert list(ck["meta"]["train"]) == SAVED_TRAIN_KEYS
    assert ck["meta"]["train"]["kd"] is False and ck["meta"]["train"]["backbone"] == "student"
    rows = [json.loads(line) for line in log.read_text().splitlines()]
    assert len(rows) == summary["epochs_run"] >= 1
    assert {"epoch", "wall_s", "train_loss", "val_mIoU", "lr"} <= set(rows[0])


def test_teacher_gets_no_gradient_in_distillation(tiny_data: Path, teacher_ckpt: Path) -> None:
    teacher = load_teacher(teacher_ckpt)
    before = {k: v.clone() for k, v in teacher.state_dict().items()}
    assert not any(p.requires_grad for p in teacher.parameters())
    split = load_split(tiny_data, split="train", task="full")
    net = AffordanceNet(ModelConfig.default(backbone="student", dim=384)).train()
    data = prepare_split(
        split.points[:4], seen_targets(split.labels[:4]), net=net.backbone, root=None
    )
    xyz = torch.from_numpy(data.points)
    distiller = Distiller(teacher.feat_dim, 384)
    text = get_text_encoder("minilm").encode(list(SEEN))
    log_probs, feats = net(xyz, text, fps_sorted=True)
    idx = anchor_neighbours(xyz)
    f_t = teacher.features(xyz, fps_sorted=True)
    losses = distiller(feats, teacher_targets(f_t, idx, distiller.cfg), idx)
    assert losses["geo"] > 0 and losses["att"] > 0
    (point_loss(log_probs, torch.from_numpy(data.targets)) + losses["kd"]).backward()
    assert all(p.grad is None for p in teacher.parameters())
    assert all(torch.equal(before[k], v) for k, v in teacher.state_dict().items())
    assert net.backbone.out.weight.grad is not None and distiller.att.qkv.weight.grad is not None


def test_train_student_with_kd_and_tpc(tiny_data: Path, teacher_ckpt: Path, tmp_path: Path) -> None:
    log = tmp_path / "kd.jsonl"
    cfg = TrainConfig(mode="student", epochs=1, max_steps=1, head="tpc")
    train(
        cfg, data=tiny_data, out=tmp_path / "kd.pt", teacher=teacher_ckpt, log=log, progress=False
    )
    row = json.loads(log.read_text().splitlines()[0])
    assert row["train_att"] > 0 and row["train_geo"] > 0
    assert read_checkpoint(tmp_path / "kd.pt")["config"]["head"] == "tpc"


def test_evaluate_teacher_on_parts(tiny_data: Path, teacher_ckpt: Path) -> None:
    r = evaluate_checkpoint(checkpoint=teacher_ckpt, data=tiny_data, split="val", progress=False)
    assert r["task"] == "parts" and len(r["iou"]) == len(r["classes"]) > 19
    assert 0.0 <= r["mIoU"] <= 1.0
