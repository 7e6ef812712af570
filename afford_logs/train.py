"""Training: the part-segmentation teacher, the student (KD + TPC optional), the OpenAD baseline.

Recipe (OpenAD / OpenKD): 2048 points, Adam lr 1e-3, weight decay 1e-4, batch 16, learning
rate x0.5 every 20 epochs, weighted NLL with ``w_c = (max_k n_k / n_c)^(1/3)`` class weights.

Held-out labels (:data:`afford_logs.labels.HELD_OUT`) never reach the loss: their points get
the ignore index (they are not turned into ``none``), and the softmax during training runs over
the 16 seen labels only, so the model is not even pushed away from the held-out words.

What depends on a cloud alone is computed once per cloud and cached beside the dataset
(:mod:`afford_logs.model.structure`): its FPS order, the network's neighbourhoods at every
level, and for distillation the frozen teacher's targets; a step then runs the student's
arithmetic only. The augmentation of the object frame (:mod:`afford_logs.model.augment`:
yaw, tilt, uniform scale, jitter) is drawn per cloud from (seed, epoch, cloud), so a run is
repeatable whatever the number of processes and a resumed run continues exactly.

Model selection uses the val split only (mIoU over the seen classes, seen names as queries,
held-out points left out): the checkpoint is rewritten whenever val improves, the state to
resume from (``<out>.last.pt``) after every epoch, one JSON line per epoch to ``log``. Under
``torchrun`` the run is data-parallel (:mod:`afford_logs.model.parallel`); rank 0 writes.
"""

from __future__ import annotations

import copy
import json
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from afford_logs.data.training import data_sources, load_training_sources, seen_targets
from afford_logs.errors import ConfigError
from afford_logs.evaluate import METRIC_KEYS, evaluate_net
from afford_logs.labels import AFFORDANCES, SEEN, SYNONYMS
from afford_logs.model import parallel
from afford_logs.model.augment import augment_clouds
from afford_logs.model.backbones import TEACHER_ARCHS, TeacherConfig, TeacherNet, count_parameters
from afford_logs.model.distill import (
    DistillConfig,
    Distiller,
    Objective,
    TeacherTargets,
    anchor_neighbours,
    teacher_target_arrays,
    teacher_targets,
)
from afford_logs.model.network import (
    AffordanceNet,
    ModelConfig,
    load_teacher,
    read_checkpoint,
    read_train_state,
    save_checkpoint,
    save_train_state,
)
from afford_logs.model.structure import (
    TrainingSplit,
    batch_tensors,
    cache_root,
    cached_arrays,
    concat_splits,
    file_digest,
    prepare_split,
)
from afford_logs.model.text import get_text_encoder

__all__ = ["TrainConfig", "Trainer", "check_config", "seen_targets", "train"]

MODES: tuple[str, ...] = ("teacher", "student", "baseline")
DEFAULT_BACKBONE = {"teacher": "teacher", "student": "student", "baseline": "openad_pn2"}


@dataclass
class TrainConfig:
    """Every option of a training run; saved whole in the checkpoint's meta (``meta["train"]``).

    ``mode``: ``teacher`` (part segmentation on the ``parts`` task), ``student`` (our backbone)
    or ``baseline`` (OpenAD: ``openad_pn2`` + cosine head, no KD). ``backbone=None`` takes the
    mode's default; ``kd=None`` turns knowledge distillation on when a teacher checkpoint is
    given. :func:`check_config` fills both in, so a saved config never holds None there.
    ``max_steps`` stops early (smoke runs); ``patience`` stops when the val mIoU has not
    improved for that many epochs. ``augment``: the object-frame augmentation
    (:class:`~afford_logs.model.augment.AugmentConfig` defaults). ``cache``: per-cloud arrays
    computed once and kept beside the dataset. ``att_points``: anchors of attention transfer.
    ``teacher_arch``: the network of ``mode="teacher"`` (``wide`` or ``pn2_ssg``).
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
    augment: bool = True
    cache: bool = True
    att_points: int = 128
    patience: int | None = None
    teacher_arch: str = "wide"


RESUMABLE_CHANGES = ("epochs", "max_steps", "patience", "device")  # what --resume may change


def check_config(cfg: TrainConfig, *, teacher: str | Path | None = None) -> TrainConfig:
    """Return ``cfg`` with the mode's defaults filled in; :class:`ConfigError` if options clash.

    ``teacher`` is the teacher checkpoint the run would distil from (KD needs one).
    """
    if cfg.mode not in MODES:
        raise ConfigError(f"unknown training mode {cfg.mode!r}: use one of {', '.join(MODES)}")
    for name, low in (("epochs", 1), ("batch", 2), ("max_steps", 1), ("patience", 1)):
        value = getattr(cfg, name)
        if value is not None and value < low:
            raise ConfigError(f"--{name.replace('_', '-')} {value}: must be at least {low}")
    if cfg.att_points < 1:
        raise ConfigError(f"--att-points {cfg.att_points}: must be at least 1")
    if not (math.isfinite(cfg.lr) and cfg.lr > 0):
        raise ConfigError(f"--lr {cfg.lr}: must be a positive number")
    for name in ("w_att", "w_geo"):
        if not (math.isfinite(getattr(cfg, name)) and getattr(cfg, name) >= 0):
            raise ConfigError(f"--{name.replace('_', '-')} {getattr(cfg, name)}: must be >= 0")
    if cfg.teacher_arch not in TEACHER_ARCHS:
        raise ConfigError(f"--teacher-arch {cfg.teacher_arch!r}: use one of {TEACHER_ARCHS}")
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


class Trainer:
    """One training run in named steps: :meth:`load_data`, :meth:`build_model`,
    :meth:`prepare_data`, :meth:`train_epoch`, :meth:`validate`, :meth:`save_checkpoint`,
    :meth:`save_state` / :meth:`load_state`; :meth:`fit` runs them.

    Takes :func:`train`'s arguments, every one spelled out (``train`` has the defaults).
    """

    def __init__(
        self,
        cfg: TrainConfig,
        *,
        data: str | Path | Sequence[str | Path],
        out: str | Path,
        teacher: str | Path | None,
        clip_checkpoint: str | Path | None,
        log: str | Path | None,
        progress: bool,
        resume: bool,
        init: str | Path | None = None,
    ) -> None:
        self.cfg = check_config(cfg, teacher=teacher)
        self.init = Path(init) if init else None
        # read before the data and the text model are loaded, so a wrong path fails at once
        self.init_checkpoint = read_checkpoint(self.init) if self.init and not resume else None
        self.sources = data_sources(data, self.cfg.task)
        self.out, self.teacher = Path(out), teacher
        self.clip_checkpoint = clip_checkpoint
        self.log = Path(log) if log else None
        self.resume = resume
        self.ctx = parallel.init_from_env(self.cfg.device)
        self.progress = progress and self.ctx.is_main
        self.device = parallel.device_for(self.cfg.device, self.ctx)
        if self.cfg.batch % self.ctx.world:
            raise ConfigError(
                f"--batch {self.cfg.batch} does not split over {self.ctx.world} processes: "
                "use a multiple of the process count"
            )
        torch.manual_seed(self.cfg.seed)
        self.step = 0
        self.epoch = 0
        self.best = -math.inf
        self.since_best = 0
        self.history: list[dict[str, Any]] = []
        self.meta: dict[str, Any] = {}
        self.t0 = time.perf_counter()
        self.wall_before = 0.0  # wall time of the run before it was resumed

    @property
    def state_path(self) -> Path:
        """Where the state to resume from is kept: ``<out stem>.last.pt`` beside ``out``."""
        return self.out.with_name(f"{self.out.stem}.last{self.out.suffix or '.pt'}")

    # ------------------------------------------------------------------------------- data

    def load_data(self) -> None:
        """Load the train and val splits of every source as training targets and weights."""
        loaded = load_training_sources(self.sources, teacher=self.cfg.mode == "teacher")
        self.raw, self.labels = loaded.splits, loaded.labels
        self.weight = torch.from_numpy(loaded.weight)

    def prepare_data(self) -> None:
        """FPS-order the clouds and compute (or read) their cached structure and, for KD, the
        teacher's targets; rank 0 builds the caches while the other ranks wait, then reads."""
        backbone = self.net.backbone if isinstance(self.net, AffordanceNet) else self.net
        shape_net = copy.deepcopy(backbone).cpu()  # structure needs no weights: CPU, numpy
        if self.ctx.is_main or not self.cfg.cache:
            prepared = self._prepare_all(shape_net)
        parallel.barrier(self.ctx)
        if not self.ctx.is_main and self.cfg.cache:
            prepared = self._prepare_all(shape_net)
        if self.teacher_net is not None:
            self.teacher_net.to(self.device)
        self.train_data, self.val_data, self.raw = prepared["train"], prepared["val"], {}
        self.meta.update(train_shapes=len(self.train_data), val_shapes=len(self.val_data))

    def _prepare_all(self, backbone: torch.nn.Module) -> dict[str, TrainingSplit]:
        out = {}
        for split, parts in self.raw.items():
            items = []
            for folder, points, targets in parts:
                root = cache_root(folder) if self.cfg.cache else None
                item = prepare_split(
                    points, targets, net=backbone, root=root, progress=self.progress
                )
                if self.teacher_net is not None and root is not None and split == "train":
                    item = self._with_teacher_targets(item, root)
                items.append(item)
            out[split] = concat_splits(items)
        return out

    def _with_teacher_targets(self, split: TrainingSplit, root: Path) -> TrainingSplit:
        """Attach the frozen teacher's distillation targets (computed once, float16)."""
        assert self.teacher_net is not None and self.distiller is not None
        dcfg = self.distiller.cfg
        teacher = self.teacher_net.cpu()  # the cache is built on the CPU, then moved
        key = {
            "data": split.digest,
            "teacher": self.teacher_digest,
            "anchor_ratio": dcfg.anchor_ratio,
            "k": dcfg.k,
            "att_points": dcfg.att_points,
        }
        extra = cached_arrays(
            root=root,
            name="teacher",
            key=key,
            count=len(split),
            compute=lambda a, b: teacher_target_arrays(teacher, split.points, a, b, dcfg),
            chunk=32,
            progress=self.progress,
        )
        return replace(split, extra=extra)

    # ------------------------------------------------------------------------------ model

    def build_model(self) -> None:
        """Build the network (and for KD the frozen teacher and the distiller), the optimiser
        and the step schedule; embed the seen labels once with the frozen text encoder."""
        cfg = self.cfg
        self.text: torch.Tensor | None = None
        self.label_embeddings: tuple[list[str], torch.Tensor] | None = None
        self.distiller: Distiller | None = None
        self.teacher_net: TeacherNet | None = None
        self.teacher_digest = ""
        if cfg.mode == "teacher":
            teacher_cfg = TeacherConfig(num_classes=len(self.labels), arch=cfg.teacher_arch)
            self.net: torch.nn.Module = TeacherNet(teacher_cfg)
            self.model_config: dict[str, Any] = asdict(teacher_cfg)
        else:
            encoder = get_text_encoder(
                cfg.text_encoder, checkpoint=self.clip_checkpoint, device="cpu"
            )
            cache_labels = list(dict.fromkeys(AFFORDANCES + SYNONYMS))
            self.label_embeddings = (cache_labels, encoder.encode(cache_labels).cpu())
            self.text = encoder.encode(list(SEEN)).to(self.device)  # (16, D)
            assert cfg.backbone is not None  # check_config filled it in
            mcfg = ModelConfig.default(backbone=cfg.backbone, head=cfg.head, dim=encoder.dim)
            self.net = AffordanceNet(mcfg)
            self.model_config = asdict(mcfg)
            if cfg.kd:
                assert self.teacher is not None  # check_config: KD needs a teacher
                self.teacher_net = load_teacher(self.teacher, device="cpu")
                self.teacher_digest = file_digest(self.teacher)
                distill_cfg = DistillConfig(
                    w_att=cfg.w_att, w_geo=cfg.w_geo, att_points=cfg.att_points
                )
                self.distiller = Distiller(self.teacher_net.feat_dim, encoder.dim, distill_cfg)
        if self.ctx.enabled:
            parallel.convert_sync_batchnorm(self.net)
        self.objective = Objective(self.net, self.distiller, self.weight).to(self.device)
        self.net.train()
        self.model = self.objective
        if self.ctx.enabled:
            from torch.nn.parallel import DistributedDataParallel

            ids = [self.device.index] if self.device.type == "cuda" else None
            self.model = DistributedDataParallel(self.objective, device_ids=ids)
        self.opt = torch.optim.Adam(
            self.objective.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay
        )
        self.sched = torch.optim.lr_scheduler.StepLR(
            self.opt, step_size=cfg.step_epochs, gamma=cfg.gamma
        )
        self.meta = {
            "train": asdict(cfg),
            "data": ",".join(f"{f.name}:{t}" for f, t in self.sources)
            if len(self.sources) > 1
            else self.sources[0][0].name,
            "params": count_parameters(self.net),
            "processes": self.ctx.world,
        }

    def init_weights(self) -> None:
        """Start from the weights of the checkpoint :attr:`init` (fine-tuning): it must be of
        this run's kind, network and text encoder; :class:`ConfigError` names what differs.
        The optimiser, the schedule and (for KD) the distiller's projections start fresh."""
        assert self.init is not None and self.init_checkpoint is not None
        obj = self.init_checkpoint
        kind = "teacher" if self.cfg.mode == "teacher" else "affordance"
        if obj["kind"] != kind:
            raise ConfigError(
                f"--init {self.init}: a {obj['kind']} checkpoint, but `train {self.cfg.mode}` "
                f"needs a {kind} one"
            )
        theirs = json.loads(json.dumps(obj["config"]))
        ours = json.loads(json.dumps(self.model_config))
        differ = sorted(k for k in ours.keys() | theirs.keys() if ours.get(k) != theirs.get(k))
        if differ:
            raise ConfigError(
                f"--init {self.init}: its network differs from this run's in "
                f"{', '.join(differ)} ({', '.join(f'{k}={theirs.get(k)!r}' for k in differ)}); "
                "pass the options it was trained with (--backbone, --head, --text-encoder)"
            )
        if kind == "affordance" and obj.get("text_encoder") != self.cfg.text_encoder:
            raise ConfigError(
                f"--init {self.init}: trained with the {obj.get('text_encoder')} text encoder, "
                f"this run uses {self.cfg.text_encoder}; pass --text-encoder "
                f"{obj.get('text_encoder')}"
            )
        try:
            self.net.load_state_dict(obj["model"])
        except RuntimeError as err:
            raise ConfigError(
                f"--init {self.init}: its weights do not fit this run's network: "
                + str(err).splitlines()[0]
            ) from err
        parent = obj.get("meta") or {}
        self.meta["init"] = {  # the lineage: what the starting weights were and how trained
            "checkpoint": self.init.name,
            "sha256": file_digest(self.init),
            **{k: parent[k] for k in ("train", "data", "steps", "init") if k in parent},
        }

    # ------------------------------------------------------------------------------ steps

    def _out_of_steps(self) -> bool:
        return self.cfg.max_steps is not None and self.step >= self.cfg.max_steps

    def _batch(self, rows: NDArray[np.int64], epoch: int) -> dict[str, Any]:
        """Tensors of one shard: augmented clouds, targets, structure and KD targets.

        Structure and teacher targets belong to the cloud before augmentation, cached or not:
        without the cache they are computed here, each step, the way the cache would hold
        them, so caching changes the speed of a run and nothing else.
        """
        cfg, dev, data = self.cfg, self.device, self.train_data
        clean = torch.from_numpy(data.points[rows]).to(dev)
        xyz = augment_clouds(clean, rows, seed=cfg.seed, epoch=epoch) if cfg.augment else clean
        out: dict[str, Any] = {"xyz": xyz, "target": torch.from_numpy(data.targets[rows]).to(dev)}
        backbone = self.net.backbone if isinstance(self.net, AffordanceNet) else self.net
        with torch.no_grad():
            out["structure"] = (
                batch_tensors(data.structure, rows, dev)
                if data.structure
                else backbone.structure(clean)
            )
        out["targets"] = out["anchor_idx"] = None
        if self.distiller is None:
            return out
        if data.extra:
            extra = batch_tensors(data.extra, rows, dev)
            out["anchor_idx"] = extra["anchor_idx"]
            out["targets"] = TeacherTargets(extra["t_features"], extra["t_relations"])
        else:
            assert self.teacher_net is not None
            dcfg = self.distiller.cfg
            with torch.no_grad():
                idx = anchor_neighbours(clean, ratio=dcfg.anchor_ratio, k=dcfg.k)
                f_t = self.teacher_net.features(clean, fps_sorted=True)
            out["anchor_idx"], out["targets"] = idx, teacher_targets(f_t, idx, dcfg)
        return out

    def train_epoch(self, epoch: int) -> dict[str, float]:
        """Run one pass over the train split; return the mean losses (loss, point, att, geo)."""
        from tqdm import tqdm

        cfg = self.cfg
        sums = {"loss": 0.0, "point": 0.0, "att": 0.0, "geo": 0.0}
        batches = parallel.epoch_batches(
            len(self.train_data), cfg.batch, seed=cfg.seed, epoch=epoch, ctx=self.ctx
        )
        bar = tqdm(
            batches,
            desc=f"{cfg.mode} epoch {epoch}/{cfg.epochs}",
            unit="step",
            disable=not self.progress,
            leave=False,
        )
        steps = 0
        for rows in bar:
            b = self._batch(rows, epoch)
            loss, parts = self.model(
                b["xyz"],
                b["target"],
                text=self.text,
                structure=b["structure"],
                targets=b["targets"],
                anchor_idx=b["anchor_idx"],
                ctx=self.ctx,
            )
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            self.opt.step()
            for k, v in parts.items():
                sums[k] += v
            self.step += 1
            steps += 1
            bar.set_postfix(loss=f"{sums['loss'] / steps:.4f}")
            if self._out_of_steps():
                break
        bar.close()
        self.sched.step()
        if self.ctx.enabled:  # each rank holds its shards' parts of the batch losses
            total = torch.tensor(list(sums.values()), dtype=torch.float64)
            torch.distributed.all_reduce(total)
            sums = dict(zip(sums, total.tolist(), strict=True))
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

    # ------------------------------------------------------------------------ persistence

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

    def save_state(self, wall_s: float) -> None:
        """Write what a resumed run needs: weights, optimiser, schedule, RNG, progress."""
        save_train_state(
            self.state_path,
            {
                "cfg": asdict(self.cfg),
                "epoch": self.epoch,
                "step": self.step,
                "best": self.best,
                "since_best": self.since_best,
                "history": self.history,
                "meta": self.meta,
                "wall_s": wall_s,
                "objective": self.objective.state_dict(),
                "opt": self.opt.state_dict(),
                "sched": self.sched.state_dict(),
                "torch_rng": torch.get_rng_state(),
            },
        )

    def load_state(self) -> None:
        """Continue from :attr:`state_path`; :class:`ConfigError` if other options trained it."""
        path = self.state_path
        state = read_train_state(path)
        saved, now = state["cfg"], asdict(self.cfg)
        changed = [k for k in now if k not in RESUMABLE_CHANGES and saved.get(k) != now[k]]
        if changed:
            raise ConfigError(
                f"--resume: {path} was trained with other options "
                f"({', '.join(f'{k}={saved.get(k)!r}' for k in changed)}); pass the same ones"
            )
        self.objective.load_state_dict(state["objective"])
        self.opt.load_state_dict(state["opt"])
        self.sched.load_state_dict(state["sched"])
        torch.set_rng_state(state["torch_rng"])
        self.epoch, self.step = state["epoch"], state["step"]
        self.best, self.since_best = state["best"], state["since_best"]
        self.history, self.wall_before = state["history"], state["wall_s"]
        self.meta.update({k: v for k, v in state["meta"].items() if k != "train"})

    def _record(self, row: dict[str, Any]) -> None:
        """Keep an epoch's row; append it to the log; print its line."""
        from tqdm import tqdm

        self.history.append(row)
        if self.log and self.ctx.is_main:
            with self.log.open("a", encoding="utf-8") as fh:
                fh.write(json.dumps(row) + "\n")
        if self.progress:
            tqdm.write(
                f"epoch {row['epoch']}: loss {row['train_loss']:.4f}  "
                f"val mIoU {100 * row['val_mIoU']:.2f}  Acc {100 * row['val_Acc']:.2f}  "
                f"({row['wall_s']:.0f} s){'  *' if row['best'] else ''}"
            )

    # -------------------------------------------------------------------------------- run

    def _end_epoch(self, epoch: int, losses: dict[str, float]) -> bool:
        """Validate (rank 0), keep the best checkpoint, log; return whether to stop."""
        wall = round(self.wall_before + time.perf_counter() - self.t0, 2)
        stop = self._out_of_steps()
        if self.ctx.is_main:
            val = self.validate()
            row: dict[str, Any] = {
                "epoch": epoch,
                "steps": self.step,
                "lr": self.opt.param_groups[0]["lr"],
                "wall_s": wall,
                **{f"train_{k}": v for k, v in losses.items()},
                **{f"val_{k}": val[k] for k in METRIC_KEYS},
            }
            row["best"] = val["mIoU"] > self.best
            if row["best"]:
                self.best, self.since_best = val["mIoU"], 0
                self.save_checkpoint(epoch=epoch, val=val, wall_s=wall)
            else:
                self.since_best += 1
            self._record(row)
            self.epoch = epoch
            self.save_state(wall)
            patience = self.cfg.patience
            stop = stop or (patience is not None and self.since_best >= patience)
        self.epoch = epoch
        if self.ctx.enabled:  # every rank stops with rank 0
            flag = torch.tensor([float(stop)], device=self.device)
            torch.distributed.broadcast(flag, src=0)
            stop = bool(flag.item())
        return stop

    def fit(self) -> dict[str, Any]:
        """Build, then train epoch by epoch, keeping the checkpoint of the best val mIoU."""
        try:
            self.load_data()
            self.build_model()
            if self.init_checkpoint is not None:  # a resumed run has its own weights
                self.init_weights()
            self.prepare_data()
            if self.resume:
                self.load_state()
            elif self.log and self.ctx.is_main:
                self.log.parent.mkdir(parents=True, exist_ok=True)
                self.log.write_text("")
            stopped = self._out_of_steps() or (
                self.cfg.patience is not None and self.since_best >= self.cfg.patience
            )
            for epoch in range(self.epoch + 1, self.cfg.epochs + 1):
                if stopped:
                    break
                stopped = self._end_epoch(epoch, self.train_epoch(epoch))
        finally:
            parallel.shutdown(self.ctx)
        return {
            "out": str(self.out),
            "rank": self.ctx.rank,
            "mode": self.cfg.mode,
            "epochs_run": len(self.history),
            "steps": self.step,
            "best_val_mIoU": self.best,
            "wall_s": round(self.wall_before + time.perf_counter() - self.t0, 2),
            "params": count_parameters(self.net),
            "history": self.history,
        }


def train(
    cfg: TrainConfig,
    *,
    data: str | Path | Sequence[str | Path],
    out: str | Path,
    teacher: str | Path | None = None,
    clip_checkpoint: str | Path | None = None,
    log: str | Path | None = None,
    progress: bool = True,
    resume: bool = False,
    init: str | Path | None = None,
) -> dict[str, Any]:
    """Train the model ``cfg`` describes on the dataset folder(s) ``data``; return a summary.

    ``data``: a folder, or several (``DIR`` or ``DIR:full`` / ``DIR:partial``) trained
    together. The best checkpoint (by val mIoU) goes to ``out``; ``teacher`` is the teacher
    checkpoint for KD, ``clip_checkpoint`` the local CLIP file for ``cfg.text_encoder ==
    "clip"``, ``log`` a JSON-lines file with one row per epoch. ``resume`` continues from the
    state of the last finished epoch; ``init`` a checkpoint whose weights the run starts from
    (fine-tuning). :class:`ConfigError` on options that clash.
    """
    trainer = Trainer(
        cfg,
        data=data,
        out=out,
        teacher=teacher,
        clip_checkpoint=clip_checkpoint,
        log=log,
        progress=progress,
        resume=resume,
        init=init,
    )
    return trainer.fit()


if __name__ == "__main__":  # torchrun --nproc-per-node N -m afford_logs.train student ...
    from afford_logs.cli.train import train as _train_command

    _train_command(prog_name="python -m afford_logs.train")
