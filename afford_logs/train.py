"""Training: the part-segmentation teacher, the student (KD + TPC optional), the OpenAD baseline.

Recipe (OpenAD / OpenKD): 2048 points, Adam lr 1e-3, weight decay 1e-4, batch 16, learning
rate x0.5 every 20 epochs, weighted NLL with ``w_c = (max_k n_k / n_c)^(1/3)`` class weights.

Held-out labels (:data:`afford_logs.labels.HELD_OUT`) never reach the loss: their points get
the ignore index (they are not turned into ``none``), and the softmax during training runs over
the 16 seen labels only, so the model is not even pushed away from the held-out words.

Every cloud is put in FPS order once before training (C++ ``fpsample``), so the networks take
their sampling levels as prefixes (see :mod:`afford_logs.model.pointnet2`). Model selection
uses the val split only: its mIoU over the seen classes, with the seen names as queries and
held-out points left out. The checkpoint is (re)written whenever val improves, so a stopped
run leaves its best model; one JSON line per epoch goes to ``log``.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from afford_logs.errors import CheckpointError, DatasetError
from afford_logs.evaluate import confusion_matrix, metrics_from_confusion
from afford_logs.labels import AFFORDANCES, HELD_OUT_IDS, SEEN, SYNONYMS
from afford_logs.model.backbones import TeacherConfig, TeacherNet, count_parameters
from afford_logs.model.distill import IGNORE_INDEX, DistillConfig, Distiller, point_loss
from afford_logs.model.network import AffordanceNet, ModelConfig, load_teacher, save_checkpoint
from afford_logs.model.sampling import FPS_PREFIX, fps_order_batch
from afford_logs.model.text import get_text_encoder

MODES: tuple[str, ...] = ("teacher", "student", "baseline")


@dataclass
class TrainConfig:
    """Every option of a training run (saved in the checkpoint's meta)."""

    mode: str = "student"
    epochs: int = 60
    batch: int = 16
    lr: float = 1e-3
    weight_decay: float = 1e-4
    step_epochs: int = 20
    gamma: float = 0.5
    task: str = "full"
    backbone: str | None = None
    head: str = "cosine"
    kd: bool = False
    text_encoder: str = "minilm"
    device: str = "cpu"
    seed: int = 0
    max_steps: int | None = None
    w_att: float = 0.9
    w_geo: float = 0.7


@dataclass(frozen=True, eq=False)
class Prepared:
    """One split in FPS order: points (M, N, 3) float32, targets (M, N) int64."""

    points: NDArray[np.float32]
    targets: NDArray[np.int64]
    raw_labels: NDArray[np.int64]


def seen_targets(labels: NDArray[np.int64]) -> NDArray[np.int64]:
    """Map class ids (19) to indices into SEEN (16); held-out points -> IGNORE_INDEX."""
    lut = np.full(len(AFFORDANCES), IGNORE_INDEX, dtype=np.int64)
    for i, name in enumerate(SEEN):
        lut[AFFORDANCES.index(name)] = i
    return lut[labels]


def prepare(
    points: NDArray[np.float32],
    targets: NDArray[np.int64],
    raw: NDArray[np.int64],
    *,
    progress: bool = False,
    desc: str = "fps order",
) -> Prepared:
    """Put every cloud in FPS order (first 512 rows = its FPS sample), labels alongside."""
    from tqdm import tqdm

    order = np.empty(points.shape[:2], dtype=np.int64)
    chunk = 256
    for s in tqdm(range(0, len(points), chunk), desc=desc, disable=not progress, leave=False):
        order[s : s + chunk] = fps_order_batch(points[s : s + chunk], FPS_PREFIX)
    return Prepared(
        points=np.ascontiguousarray(
            np.take_along_axis(points, order[..., None], axis=1), np.float32
        ),
        targets=np.take_along_axis(targets, order, axis=1),
        raw_labels=np.take_along_axis(raw, order, axis=1),
    )


def _batches(n: int, batch: int, rng: np.random.Generator) -> list[NDArray[np.int64]]:
    perm = rng.permutation(n)
    out = [perm[s : s + batch] for s in range(0, n, batch)]
    if len(out) > 1 and len(out[-1]) < 2:  # BatchNorm needs 2+ clouds
        out = out[:-1]
    return out


def _device(name: str) -> torch.device:
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise CheckpointError(f"--device {name}: no CUDA device available; use --device cpu")
    return torch.device(name)


def evaluate_net(
    net: torch.nn.Module,
    data: Prepared,
    *,
    text: torch.Tensor | None,
    num_classes: int,
    device: torch.device,
    batch: int = 32,
) -> dict[str, Any]:
    """Metrics of ``net`` on prepared data (targets as trained: seen indices or part ids)."""
    was_training = net.training
    net.eval()
    conf = np.zeros((num_classes, num_classes), dtype=np.int64)
    with torch.inference_mode():
        for s in range(0, len(data.points), batch):
            xyz = torch.from_numpy(data.points[s : s + batch]).to(device)
            out = net(xyz, text, fps_sorted=True) if text is not None else net(xyz, fps_sorted=True)
            pred = out[0].argmax(-1).cpu().numpy()
            conf += confusion_matrix(pred, data.targets[s : s + batch], num_classes=num_classes)
    net.train(was_training)
    return metrics_from_confusion(conf)


def train(
    *,
    mode: str,
    data: str | Path,
    out: str | Path,
    epochs: int = 60,
    batch: int = 16,
    lr: float = 1e-3,
    task: str = "full",
    backbone: str | None = None,
    head: str = "cosine",
    kd: bool | None = None,
    teacher: str | Path | None = None,
    text_encoder: str = "minilm",
    clip_checkpoint: str | Path | None = None,
    device: str = "cpu",
    seed: int = 0,
    max_steps: int | None = None,
    log: str | Path | None = None,
    w_att: float = 0.9,
    w_geo: float = 0.7,
    progress: bool = True,
) -> dict[str, Any]:
    """Train one model and write its checkpoint to ``out``; return a summary dict.

    ``mode``: ``teacher`` (part segmentation on the ``parts`` task), ``student`` (our backbone;
    ``kd`` defaults to on when a ``teacher`` checkpoint is given) or ``baseline`` (OpenAD:
    ``openad_pn2`` + cosine head, no KD). ``max_steps`` stops early (smoke runs).
    """
    from afford_logs.data.datasets import class_weights, load_split

    if mode not in MODES:
        raise DatasetError(f"unknown training mode {mode!r}: use one of {', '.join(MODES)}")
    if mode == "baseline":
        backbone = backbone or "openad_pn2"
        if kd or head != "cosine":
            raise CheckpointError(
                "the baseline is OpenAD: cosine head, no KD (drop --kd/--tpc, or train a student)"
            )
        kd = False
    kd = bool(teacher) if kd is None else kd
    if kd and mode != "student":
        raise CheckpointError("--kd applies to `train student` only")
    if kd and not teacher:
        raise CheckpointError(
            "--kd needs --teacher CKPT (train one with `afford-logs train teacher`)"
        )
    cfg = TrainConfig(
        mode=mode,
        epochs=epochs,
        batch=batch,
        lr=lr,
        task=task,
        backbone=backbone or ("student" if mode != "teacher" else "teacher"),
        head=head,
        kd=kd,
        text_encoder=text_encoder,
        device=device,
        seed=seed,
        max_steps=max_steps,
        w_att=w_att,
        w_geo=w_geo,
    )
    dev = _device(device)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)

    split_task = "parts" if mode == "teacher" else task
    tr = load_split(data, split="train", task=split_task)
    va = load_split(data, split="val", task=split_task)
    if len(tr.points) < 2:
        raise DatasetError(f"{data}: the train split has {len(tr.points)} shapes; need at least 2")
    if mode != "teacher" and tuple(tr.class_names) != AFFORDANCES:
        raise DatasetError(
            f"{data}: the {task} split's classes are not the 19 OpenAD affordances "
            f"({', '.join(tr.class_names[:3])}, ...); use an affordance dataset"
        )

    text: torch.Tensor | None = None
    label_embeddings: tuple[list[str], torch.Tensor] | None = None
    distiller: Distiller | None = None
    teacher_net: TeacherNet | None = None
    if mode == "teacher":
        names = tuple(tr.class_names)
        num_classes = len(names)
        tr_t, va_t = tr.labels, va.labels
        weight = torch.from_numpy(class_weights(tr.labels, num_classes=num_classes)).float()
        teacher_cfg = TeacherConfig(num_classes=num_classes)
        net: torch.nn.Module = TeacherNet(teacher_cfg)
        model_config: dict[str, Any] = asdict(teacher_cfg)
        trained_labels: tuple[str, ...] = names
    else:
        encoder = get_text_encoder(text_encoder, checkpoint=clip_checkpoint, device="cpu")
        cache_labels = list(dict.fromkeys(AFFORDANCES + SYNONYMS))
        label_embeddings = (cache_labels, encoder.encode(cache_labels).cpu())
        text = encoder.encode(list(SEEN)).to(dev)  # (16, D)
        num_classes = len(SEEN)
        tr_t, va_t = seen_targets(tr.labels), seen_targets(va.labels)
        kept = tr.labels[~np.isin(tr.labels, HELD_OUT_IDS)]
        w_all = class_weights(kept, num_classes=len(AFFORDANCES))
        weight = torch.from_numpy(w_all[[AFFORDANCES.index(n) for n in SEEN]]).float()
        mcfg = ModelConfig.default(backbone=cfg.backbone or "student", head=head, dim=encoder.dim)
        net = AffordanceNet(mcfg)
        model_config = asdict(mcfg)
        trained_labels = SEEN
        if kd:
            assert teacher is not None
            teacher_net = load_teacher(teacher, device=device)
            distiller = Distiller(
                teacher_net.feat_dim, encoder.dim, DistillConfig(w_att=w_att, w_geo=w_geo)
            ).to(dev)

    train_data = prepare(tr.points, tr_t, tr.labels, progress=progress, desc="fps order (train)")
    val_data = prepare(va.points, va_t, va.labels, progress=progress, desc="fps order (val)")
    net.to(dev).train()
    weight = weight.to(dev)
    params = list(net.parameters()) + (list(distiller.parameters()) if distiller else [])
    opt = torch.optim.Adam(params, lr=lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=cfg.step_epochs, gamma=cfg.gamma)

    kind = "teacher" if mode == "teacher" else "affordance"
    meta: dict[str, Any] = {
        "train": asdict(cfg),
        "data": Path(data).name,
        "params": count_parameters(net),
        "train_shapes": int(len(tr.points)),
        "val_shapes": int(len(va.points)),
    }
    log_path = Path(log) if log else None
    if log_path:
        log_path.parent.mkdir(parents=True, exist_ok=True)
        log_path.write_text("")
    best = -math.inf
    step = 0
    t0 = time.perf_counter()
    history: list[dict[str, Any]] = []
    from tqdm import tqdm

    for epoch in range(1, epochs + 1):
        sums = {"loss": 0.0, "point": 0.0, "att": 0.0, "geo": 0.0}
        batches = _batches(len(train_data.points), batch, rng)
        bar = tqdm(
            batches,
            desc=f"{mode} epoch {epoch}/{epochs}",
            unit="step",
            disable=not progress,
            leave=False,
        )
        seen_steps = 0
        for idx in bar:
            xyz = torch.from_numpy(train_data.points[idx]).to(dev)
            target = torch.from_numpy(train_data.targets[idx]).to(dev)
            if mode == "teacher":
                log_probs, _ = net(xyz, fps_sorted=True)
            else:
                log_probs, feats = net(xyz, text, fps_sorted=True)
            loss = point_loss(log_probs, target, weight)
            sums["point"] += loss.item()
            if distiller is not None and teacher_net is not None:
                with torch.no_grad():
                    f_t = teacher_net.features(xyz, fps_sorted=True)
                kd_losses = distiller(xyz, f_t, feats)
                loss = loss + kd_losses["kd"]
                sums["att"] += kd_losses["att"].item()
                sums["geo"] += kd_losses["geo"].item()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sums["loss"] += loss.item()
            step += 1
            seen_steps += 1
            bar.set_postfix(loss=f"{sums['loss'] / seen_steps:.4f}")
            if max_steps is not None and step >= max_steps:
                break
        bar.close()
        sched.step()
        val = evaluate_net(net, val_data, text=text, num_classes=num_classes, device=dev)
        row = {
            "epoch": epoch,
            "steps": step,
            "lr": opt.param_groups[0]["lr"],
            "wall_s": round(time.perf_counter() - t0, 2),
            **{f"train_{k}": v / max(seen_steps, 1) for k, v in sums.items()},
            "val_mIoU": val["mIoU"],
            "val_Acc": val["Acc"],
            "val_mAcc": val["mAcc"],
        }
        improved = val["mIoU"] > best
        if improved:
            best = val["mIoU"]
            meta.update(best_epoch=epoch, best_val=val, steps=step, wall_s=row["wall_s"])
            save_checkpoint(
                out,
                model=net,
                kind=kind,
                config=model_config,
                labels=trained_labels,
                text_encoder=None if mode == "teacher" else text_encoder,
                text_checkpoint=str(clip_checkpoint) if clip_checkpoint else None,
                label_embeddings=label_embeddings,
                meta=meta,
            )
        row["best"] = improved
        history.append(row)
        if log_path:
            with log_path.open("a", encoding="utf-8") as fh:
                fh.write(json.dumps(row) + "\n")
        if progress:
            tqdm.write(
                f"epoch {epoch}: loss {row['train_loss']:.4f}  val mIoU {100 * val['mIoU']:.2f}"
                f"  Acc {100 * val['Acc']:.2f}  ({row['wall_s']:.0f} s){'  *' if improved else ''}"
            )
        if max_steps is not None and step >= max_steps:
            break
    return {
        "out": str(out),
        "mode": mode,
        "epochs_run": len(history),
        "steps": step,
        "best_val_mIoU": best,
        "wall_s": round(time.perf_counter() - t0, 2),
        "params": count_parameters(net),
        "history": history,
    }
