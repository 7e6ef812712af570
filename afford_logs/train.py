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

One run is a :class:`TrainConfig` (saved whole in the checkpoint's meta) plus the paths it
reads and writes; :class:`Trainer` runs it in named steps (build data, build model, one epoch,
validate, checkpoint), :func:`train` is the one call.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from afford_logs.errors import ConfigError, DatasetError
from afford_logs.evaluate import METRIC_KEYS, confusion_matrix, metrics_from_confusion
from afford_logs.labels import AFFORDANCES, HELD_OUT_IDS, SEEN, SYNONYMS
from afford_logs.model.backbones import TeacherConfig, TeacherNet, count_parameters
from afford_logs.model.distill import IGNORE_INDEX, DistillConfig, Distiller, point_loss
from afford_logs.model.network import (
    AffordanceNet,
    ModelConfig,
    load_teacher,
    save_checkpoint,
    torch_device,
)
from afford_logs.model.sampling import FPS_PREFIX, fps_order_batch
from afford_logs.model.text import get_text_encoder

MODES: tuple[str, ...] = ("teacher", "student", "baseline")
DEFAULT_BACKBONE = {"teacher": "teacher", "student": "student", "baseline": "openad_pn2"}


@dataclass
class TrainConfig:
    """Every option of a training run; saved whole in the checkpoint's meta (``meta["train"]``).

    ``mode``: ``teacher`` (part segmentation on the ``parts`` task), ``student`` (our backbone)
    or ``baseline`` (OpenAD: ``openad_pn2`` + cosine head, no KD). ``backbone=None`` takes the
    mode's default; ``kd=None`` turns knowledge distillation on when a teacher checkpoint is
    given. :func:`check_config` fills both in, so a saved config never holds None there.
    ``max_steps`` stops early (smoke runs).
    """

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
    kd: bool | None = None
    text_encoder: str = "minilm"
    device: str = "cpu"
    seed: int = 0
    max_steps: int | None = None
    w_att: float = 0.9
    w_geo: float = 0.7


def check_config(cfg: TrainConfig, *, teacher: str | Path | None = None) -> TrainConfig:
    """Return ``cfg`` with the mode's defaults filled in; :class:`ConfigError` if options clash.

    ``teacher`` is the teacher checkpoint the run would distil from (KD needs one).
    """
    if cfg.mode not in MODES:
        raise ConfigError(f"unknown training mode {cfg.mode!r}: use one of {', '.join(MODES)}")
    for name, low in (("epochs", 1), ("batch", 2), ("max_steps", 1)):
        value = getattr(cfg, name)
        if value is not None and value < low:
            raise ConfigError(f"--{name.replace('_', '-')} {value}: must be at least {low}")
    kd = cfg.kd
    if cfg.mode == "baseline":
        if kd or cfg.head != "cosine":
            raise ConfigError(
                "the baseline is OpenAD: cosine head, no KD (drop --kd/--tpc, or train a student)"
            )
        kd = False
    kd = bool(teacher) if kd is None else kd
    if kd and cfg.mode != "student":
        raise ConfigError("--kd applies to `train student` only")
    if kd and not teacher:
        raise ConfigError("--kd needs --teacher CKPT (train one with `afford-logs train teacher`)")
    return replace(cfg, kd=kd, backbone=cfg.backbone or DEFAULT_BACKBONE[cfg.mode])


@dataclass(frozen=True, eq=False)
class Prepared:
    """One split in FPS order: points (M, N, 3) float32, targets (M, N) int64."""

    points: NDArray[np.float32]
    targets: NDArray[np.int64]


def seen_targets(labels: NDArray[np.int64]) -> NDArray[np.int64]:
    """Map class ids (19) to indices into SEEN (16); held-out points -> IGNORE_INDEX."""
    lut = np.full(len(AFFORDANCES), IGNORE_INDEX, dtype=np.int64)
    for i, name in enumerate(SEEN):
        lut[AFFORDANCES.index(name)] = i
    return lut[labels]


def prepare(
    points: NDArray[np.float32],
    targets: NDArray[np.int64],
    *,
    progress: bool = False,
    desc: str = "fps order",
) -> Prepared:
    """Put every cloud in FPS order (first 512 rows = its FPS sample), targets alongside."""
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
    )


def _batches(n: int, batch: int, rng: np.random.Generator) -> list[NDArray[np.int64]]:
    perm = rng.permutation(n)
    out = [perm[s : s + batch] for s in range(0, n, batch)]
    if len(out) > 1 and len(out[-1]) < 2:  # BatchNorm needs 2+ clouds
        out = out[:-1]
    return out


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


class Trainer:
    """One training run in named steps: :meth:`build_data`, :meth:`build_model`,
    :meth:`train_epoch`, :meth:`validate`, :meth:`save_checkpoint`; :meth:`fit` runs them.

    Takes :func:`train`'s arguments, every one spelled out (``train`` has the defaults).
    """

    def __init__(
        self,
        cfg: TrainConfig,
        *,
        data: str | Path,
        out: str | Path,
        teacher: str | Path | None,
        clip_checkpoint: str | Path | None,
        log: str | Path | None,
        progress: bool,
    ) -> None:
        self.cfg = check_config(cfg, teacher=teacher)
        self.data_dir, self.out, self.teacher = Path(data), out, teacher
        self.clip_checkpoint = clip_checkpoint
        self.log = Path(log) if log else None
        self.progress = progress
        self.device = torch_device(cfg.device)
        torch.manual_seed(cfg.seed)
        self.rng = np.random.default_rng(cfg.seed)
        self.step = 0
        self.best = -math.inf
        self.history: list[dict[str, Any]] = []
        self.meta: dict[str, Any] = {}
        self.t0 = time.perf_counter()

    def build_data(self) -> None:
        """Load the train and val splits, map labels to training targets, FPS-order the clouds.

        The teacher learns the part classes; the others the 16 seen affordances (held-out
        points ignored), with class weights counted on the points the loss sees.
        """
        from afford_logs.data.datasets import class_weights, load_split

        cfg = self.cfg
        split_task = "parts" if cfg.mode == "teacher" else cfg.task
        tr = load_split(self.data_dir, split="train", task=split_task)
        va = load_split(self.data_dir, split="val", task=split_task)
        if len(tr.points) < 2:
            raise DatasetError(
                f"{self.data_dir}: the train split has {len(tr.points)} shapes; need at least 2"
            )
        if cfg.mode == "teacher":
            self.labels: tuple[str, ...] = tuple(tr.class_names)
            tr_t, va_t = tr.labels, va.labels
            weight = class_weights(tr.labels, num_classes=len(self.labels))
        else:
            if tuple(tr.class_names) != AFFORDANCES:
                raise DatasetError(
                    f"{self.data_dir}: the {cfg.task} split's classes are not the 19 OpenAD "
                    f"affordances ({', '.join(tr.class_names[:3])}, ...); use an affordance dataset"
                )
            self.labels = SEEN
            tr_t, va_t = seen_targets(tr.labels), seen_targets(va.labels)
            kept = tr.labels[~np.isin(tr.labels, HELD_OUT_IDS)]
            w_all = class_weights(kept, num_classes=len(AFFORDANCES))
            weight = w_all[[AFFORDANCES.index(n) for n in SEEN]]
        self.weight = torch.from_numpy(weight).float().to(self.device)
        self.train_data = prepare(tr.points, tr_t, progress=self.progress, desc="fps order (train)")
        self.val_data = prepare(va.points, va_t, progress=self.progress, desc="fps order (val)")

    def build_model(self) -> None:
        """Build the network (and for KD the frozen teacher and the distiller), the optimiser
        and the step schedule; embed the seen labels once with the frozen text encoder."""
        cfg, dev = self.cfg, self.device
        self.text: torch.Tensor | None = None
        self.label_embeddings: tuple[list[str], torch.Tensor] | None = None
        self.distiller: Distiller | None = None
        self.teacher_net: TeacherNet | None = None
        if cfg.mode == "teacher":
            teacher_cfg = TeacherConfig(num_classes=len(self.labels))
            self.net: torch.nn.Module = TeacherNet(teacher_cfg)
            self.model_config: dict[str, Any] = asdict(teacher_cfg)
        else:
            encoder = get_text_encoder(
                cfg.text_encoder, checkpoint=self.clip_checkpoint, device="cpu"
            )
            cache_labels = list(dict.fromkeys(AFFORDANCES + SYNONYMS))
            self.label_embeddings = (cache_labels, encoder.encode(cache_labels).cpu())
            self.text = encoder.encode(list(SEEN)).to(dev)  # (16, D)
            assert cfg.backbone is not None  # check_config filled it in
            mcfg = ModelConfig.default(backbone=cfg.backbone, head=cfg.head, dim=encoder.dim)
            self.net = AffordanceNet(mcfg)
            self.model_config = asdict(mcfg)
            if cfg.kd:
                assert self.teacher is not None  # check_config: KD needs a teacher
                self.teacher_net = load_teacher(self.teacher, device=cfg.device)
                distill_cfg = DistillConfig(w_att=cfg.w_att, w_geo=cfg.w_geo)
                self.distiller = Distiller(self.teacher_net.feat_dim, encoder.dim, distill_cfg)
                self.distiller.to(dev)
        self.net.to(dev).train()
        params = list(self.net.parameters())
        if self.distiller is not None:
            params += list(self.distiller.parameters())
        self.opt = torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.sched = torch.optim.lr_scheduler.StepLR(
            self.opt, step_size=cfg.step_epochs, gamma=cfg.gamma
        )
        self.meta = {
            "train": asdict(cfg),
            "data": self.data_dir.name,
            "params": count_parameters(self.net),
            "train_shapes": len(self.train_data.points),
            "val_shapes": len(self.val_data.points),
        }

    def _out_of_steps(self) -> bool:
        return self.cfg.max_steps is not None and self.step >= self.cfg.max_steps

    def train_epoch(self, epoch: int) -> dict[str, float]:
        """Run one pass over the train split; return the mean losses (loss, point, att, geo)."""
        from tqdm import tqdm

        cfg, dev = self.cfg, self.device
        sums = {"loss": 0.0, "point": 0.0, "att": 0.0, "geo": 0.0}
        bar = tqdm(
            _batches(len(self.train_data.points), cfg.batch, self.rng),
            desc=f"{cfg.mode} epoch {epoch}/{cfg.epochs}",
            unit="step",
            disable=not self.progress,
            leave=False,
        )
        steps = 0
        for idx in bar:
            xyz = torch.from_numpy(self.train_data.points[idx]).to(dev)  # (B, N, 3)
            target = torch.from_numpy(self.train_data.targets[idx]).to(dev)  # (B, N)
            if self.text is None:
                log_probs, _ = self.net(xyz, fps_sorted=True)
            else:
                log_probs, feats = self.net(xyz, self.text, fps_sorted=True)  # (B, N, L)
            loss = point_loss(log_probs, target, self.weight)
            sums["point"] += loss.item()
            if self.distiller is not None and self.teacher_net is not None:
                with torch.no_grad():
                    f_t = self.teacher_net.features(xyz, fps_sorted=True)
                kd_losses = self.distiller(xyz, f_t, feats)
                loss = loss + kd_losses["kd"]
                sums["att"] += kd_losses["att"].item()
                sums["geo"] += kd_losses["geo"].item()
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            self.opt.step()
            sums["loss"] += loss.item()
            self.step += 1
            steps += 1
            bar.set_postfix(loss=f"{sums['loss'] / steps:.4f}")
            if self._out_of_steps():
                break
        bar.close()
        self.sched.step()
        return {k: v / max(steps, 1) for k, v in sums.items()}

    def validate(self) -> dict[str, Any]:
        """Metrics on the val split (seen labels as queries; held-out points left out)."""
        return evaluate_net(
            self.net,
            self.val_data,
            text=self.text,
            num_classes=len(self.labels),
            device=self.device,
        )

    def save_checkpoint(self, *, epoch: int, val: dict[str, Any], wall_s: float) -> None:
        """Write the checkpoint of the current weights, with the run's facts in its meta."""
        self.meta.update(best_epoch=epoch, best_val=val, steps=self.step, wall_s=wall_s)
        teacher = self.cfg.mode == "teacher"
        save_checkpoint(
            self.out,
            model=self.net,
            kind="teacher" if teacher else "affordance",
            config=self.model_config,
            labels=self.labels,
            text_encoder=None if teacher else self.cfg.text_encoder,
            text_checkpoint=str(self.clip_checkpoint) if self.clip_checkpoint else None,
            label_embeddings=self.label_embeddings,
            meta=self.meta,
        )

    def _record(self, row: dict[str, Any]) -> None:
        """Keep an epoch's row; append it to the log; print its line."""
        from tqdm import tqdm

        self.history.append(row)
        if self.log:
            with self.log.open("a", encoding="utf-8") as fh:
                fh.write(json.dumps(row) + "\n")
        if self.progress:
            tqdm.write(
                f"epoch {row['epoch']}: loss {row['train_loss']:.4f}  "
                f"val mIoU {100 * row['val_mIoU']:.2f}  Acc {100 * row['val_Acc']:.2f}  "
                f"({row['wall_s']:.0f} s){'  *' if row['best'] else ''}"
            )

    def fit(self) -> dict[str, Any]:
        """Build, then train epoch by epoch, keeping the checkpoint of the best val mIoU."""
        self.build_data()
        self.build_model()
        if self.log:
            self.log.parent.mkdir(parents=True, exist_ok=True)
            self.log.write_text("")
        for epoch in range(1, self.cfg.epochs + 1):
            losses = self.train_epoch(epoch)
            val = self.validate()
            row: dict[str, Any] = {
                "epoch": epoch,
                "steps": self.step,
                "lr": self.opt.param_groups[0]["lr"],
                "wall_s": round(time.perf_counter() - self.t0, 2),
                **{f"train_{k}": v for k, v in losses.items()},
                **{f"val_{k}": val[k] for k in METRIC_KEYS},
            }
            row["best"] = val["mIoU"] > self.best
            if row["best"]:
                self.best = val["mIoU"]
                self.save_checkpoint(epoch=epoch, val=val, wall_s=row["wall_s"])
            self._record(row)
            if self._out_of_steps():
                break
        return {
            "out": str(self.out),
            "mode": self.cfg.mode,
            "epochs_run": len(self.history),
            "steps": self.step,
            "best_val_mIoU": self.best,
            "wall_s": round(time.perf_counter() - self.t0, 2),
            "params": count_parameters(self.net),
            "history": self.history,
        }


def train(
    cfg: TrainConfig,
    *,
    data: str | Path,
    out: str | Path,
    teacher: str | Path | None = None,
    clip_checkpoint: str | Path | None = None,
    log: str | Path | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Train the model ``cfg`` describes on the dataset folder ``data``; return a summary dict.

    The best checkpoint (by val mIoU) goes to ``out``; ``teacher`` is the teacher checkpoint
    for KD, ``clip_checkpoint`` the local CLIP file for ``cfg.text_encoder == "clip"``, ``log``
    a JSON-lines file with one row per epoch. :class:`ConfigError` on options that clash.
    """
    trainer = Trainer(
        cfg,
        data=data,
        out=out,
        teacher=teacher,
        clip_checkpoint=clip_checkpoint,
        log=log,
        progress=progress,
    )
    return trainer.fit()
