"""The affordance network (backbone + head) and its checkpoint format.

A checkpoint is a plain dict saved with ``torch.save`` and read with ``weights_only=True``::

    {"format": "afford-logs", "version": 1, "kind": "affordance" | "teacher",
     "model": state_dict, "config": asdict(ModelConfig), "labels": [...trained labels...],
     "text_encoder": "minilm" | "clip" | None, "text_checkpoint": str | None,
     "label_embeddings": {"labels": [...], "embeddings": (L, D) float32},
     "meta": {...training facts: epochs, steps, metrics, wall time...}}

It rebuilds with nothing else: :func:`load_checkpoint` -> network + the dict.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from afford_logs.atomic import atomic_output
from afford_logs.errors import CheckpointError, ConfigError
from afford_logs.model.backbones import (
    TeacherConfig,
    TeacherNet,
    backbone_config,
    build_backbone,
    config_from_dict,
)
from afford_logs.model.heads import CosineHead, build_head

FORMAT = "afford-logs"
VERSION = 1


@dataclass
class ModelConfig:
    """Everything needed to build an :class:`AffordanceNet`."""

    backbone: str = "student"
    head: str = "cosine"
    backbone_config: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def default(
        cls, *, backbone: str = "student", head: str = "cosine", dim: int = 384
    ) -> ModelConfig:
        """Return the default config of ``backbone`` with point features of width ``dim``."""
        return cls(
            backbone=backbone,
            head=head,
            backbone_config=asdict(backbone_config(backbone, out_dim=dim)),
        )

    @property
    def dim(self) -> int:
        return int(self.backbone_config["out_dim"])


class AffordanceNet(nn.Module):
    """Backbone + head: ``forward(xyz (B, N, 3), text (L, D)) -> (log_probs (B, N, L), feats)``."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.backbone = build_backbone(
            cfg.backbone, config_from_dict(cfg.backbone, cfg.backbone_config)
        )
        self.head = build_head(cfg.head)

    def forward(
        self,
        xyz: Tensor,
        text: Tensor,
        *,
        fps_sorted: bool = False,
        structure: dict[str, Tensor] | None = None,
    ) -> tuple[Tensor, Tensor]:
        """``structure``: the backbone's precomputed neighbourhoods of ``xyz`` (FPS order)."""
        feats = self.backbone(xyz, fps_sorted=fps_sorted, structure=structure)  # (B, N, D)
        return self.head(feats, text), feats  # (B, N, L), (B, N, D)

    def log_probs(
        self,
        xyz: Tensor,
        text: Tensor,
        *,
        fps_sorted: bool = False,
        structure: dict[str, Tensor] | None = None,
    ) -> Tensor:
        """(B, N, L) ``forward``'s log-probabilities alone, for inference (no gradients).

        Where the head is the cosine one and the backbone ends in a linear output layer (the
        student), that layer is folded into the head instead of run: with ``x = W f + b`` the
        cosine needs ``x . t = f . (W^T t) + b . t`` and ``|x|^2 = f^T (W^T W) f + 2 f .
        (W^T b) + |b|^2``, products over the decoder's C (128) channels in place of a (B, N,
        D) output at the text width (384): about 3x fewer multiply-adds and no (B, N, D)
        tensor, the same values to float rounding (1e-6 in the probabilities). ``structure``:
        the backbone's neighbourhoods of ``xyz``, computed beforehand (as ``forward``'s).
        """
        fold = getattr(self.backbone, "folded_out", None)
        if (
            fold is None
            or not isinstance(self.head, CosineHead)
            or not fps_sorted
            or self.training
            or torch.is_grad_enabled()
        ):
            return self.forward(xyz, text, fps_sorted=fps_sorted, structure=structure)[0]
        f = self.backbone.point_features(xyz, structure)  # (B, N, C)
        weight, bias = fold()  # (D, C), (D,)
        t = F.normalize(text, dim=-1)  # (L, D)
        dots = f @ (weight.T @ t.T) + bias @ t.T  # (B, N, L): x . t
        square = ((f @ (weight.T @ weight)) * f).sum(-1) + 2 * (f @ (weight.T @ bias))
        square = square + bias @ bias  # (B, N): |x|^2
        inv_norm = torch.rsqrt(square.clamp_min(1e-24)).unsqueeze(-1)  # as cosine()
        return torch.log_softmax(self.head.logit_scale * dots * inv_norm, dim=-1)


def torch_device(name: str) -> torch.device:
    """Return the torch device ``name`` ("cpu", "cuda", "cuda:1"); ConfigError when it is a
    CUDA device and this machine has none."""
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"--device {name}: no CUDA device available; use --device cpu")
    try:
        return torch.device(name)
    except RuntimeError as err:
        raise ConfigError(f"--device {name}: not a torch device ({err}); use cpu or cuda") from err


def save_checkpoint(
    path: str | Path,
    *,
    model: nn.Module,
    kind: str,
    config: dict[str, Any],
    labels: tuple[str, ...] | list[str],
    text_encoder: str | None,
    label_embeddings: tuple[list[str], Tensor] | None = None,
    text_checkpoint: str | None = None,
    meta: dict[str, Any] | None = None,
) -> None:
    """Write a checkpoint atomically (temporary name in the same folder, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    obj: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "kind": kind,
        "model": state,
        "config": config,
        "labels": list(labels),
        "text_encoder": text_encoder,
        "text_checkpoint": text_checkpoint,
        "label_embeddings": None
        if label_embeddings is None
        else {
            "labels": list(label_embeddings[0]),
            "embeddings": label_embeddings[1].detach().cpu().float(),
        },
        "meta": meta or {},
    }
    with atomic_output(path, force=True) as tmp:
        torch.save(obj, tmp)


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read and validate a checkpoint dict; :class:`CheckpointError` on anything else."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} not found: train one with `afford-logs train`")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types on a non-checkpoint file
        raise CheckpointError(
            f"{path} is not a torch checkpoint ({type(err).__name__}); "
            "pass a file written by `afford-logs train`"
        ) from err
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not an afford-logs checkpoint (no 'format': '{FORMAT}')")
    for key in ("kind", "model", "config", "labels"):
        if key not in obj:
            raise CheckpointError(f"{path} is an incomplete afford-logs checkpoint: no '{key}'")
    return obj


def build_from_checkpoint(obj: dict[str, Any], *, source: str = "checkpoint") -> nn.Module:
    """Build the network described by a checkpoint dict and load its weights."""
    try:
        if obj["kind"] == "teacher":
            net: nn.Module = TeacherNet(config_from_dict("teacher", obj["config"]))
        else:
            net = AffordanceNet(ModelConfig(**obj["config"]))
        net.load_state_dict(obj["model"])
    except (TypeError, ValueError, KeyError, RuntimeError) as err:
        raise CheckpointError(
            f"{source}: weights do not fit its config: {err}".splitlines()[0]
        ) from err
    return net


def load_network(
    path: str | Path, *, kind: str, wrong_kind: str
) -> tuple[nn.Module, dict[str, Any]]:
    """Read a checkpoint of ``kind`` and build its network; return (network, checkpoint dict).

    A checkpoint of another kind raises ``CheckpointError("<path> is a <kind> checkpoint"
    + wrong_kind)``, so ``wrong_kind`` says what to pass instead.
    """
    obj = read_checkpoint(path)
    if obj["kind"] != kind:
        raise CheckpointError(f"{path} is a {obj['kind']} checkpoint{wrong_kind}")
    return build_from_checkpoint(obj, source=str(path)), obj


def load_teacher(path: str | Path, *, device: str = "cpu") -> TeacherNet:
    """Load a frozen teacher (eval mode, no gradients) from a `train teacher` checkpoint."""
    net, _ = load_network(
        path,
        kind="teacher",
        wrong_kind=", not a teacher: train one with `afford-logs train teacher`",
    )
    assert isinstance(net, TeacherNet)
    net.to(device).eval()
    for p in net.parameters():
        p.requires_grad_(False)
    return net


__all__ = [
    "AffordanceNet",
    "ModelConfig",
    "TeacherConfig",
    "build_from_checkpoint",
    "load_network",
    "load_teacher",
    "read_checkpoint",
    "save_checkpoint",
    "torch_device",
]


TRAIN_STATE_FORMAT = "afford-logs-train-state"


def save_train_state(path: str | Path, state: dict[str, Any]) -> None:
    """Write a training run's resumable state (atomically: temporary name, then rename)."""
    from afford_logs.atomic import atomic_output

    with atomic_output(Path(path), force=True) as tmp:
        torch.save({"format": TRAIN_STATE_FORMAT, **state}, tmp)


def read_train_state(path: str | Path) -> dict[str, Any]:
    """Read what :func:`save_train_state` wrote; :class:`CheckpointError` otherwise."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(
            f"--resume: no training state {path} (it is written after every epoch); "
            "start the run without --resume"
        )
    try:  # our own file: optimiser state holds plain Python objects, not only tensors
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:  # torch raises many types on a damaged file
        raise CheckpointError(f"--resume: {path} is not readable ({type(err).__name__})") from err
    if not isinstance(state, dict) or state.get("format") != TRAIN_STATE_FORMAT:
        raise CheckpointError(f"--resume: {path} is not an afford-logs training state")
    return state
