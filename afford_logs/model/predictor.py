"""Run a trained affordance checkpoint on normalised point clouds with free-text labels.

``load_predictor(path)`` rebuilds the network from the checkpoint alone; ``Predictor.predict``
takes (B, N, 3) clouds normalised as in training (centroid at 0, unit sphere) and any labels;
``Predictor.predict_points`` takes an object's points as they are (any number, any scale) and
answers for every point: sample, normalise (:mod:`afford_logs.geometry.crops`), predict, map
back. ``infer`` runs the same path on the crops of a frame, all in one forward pass.
Embeddings of the checkpoint's own labels (and OpenAD's synonyms) are cached in the
checkpoint; other labels are encoded at run time with the checkpoint's text encoder.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from afford_logs.errors import CheckpointError
from afford_logs.model.network import AffordanceNet, load_network, torch_device
from afford_logs.model.runtime import (
    DEFAULT_CHECKPOINT,
    PredictorBase,
    default_checkpoint_path,
)

__all__ = ["DEFAULT_CHECKPOINT", "Predictor", "default_checkpoint_path", "load_predictor"]


class Predictor(PredictorBase):
    """A loaded affordance network; see :func:`load_predictor`."""

    runtime = "torch"

    def __init__(
        self,
        *,
        net: AffordanceNet,
        checkpoint: dict[str, Any],
        device: str = "cpu",
        clip_checkpoint: str | Path | None = None,
        source: str = "checkpoint",
    ) -> None:
        super().__init__(
            checkpoint=checkpoint, device=device, clip_checkpoint=clip_checkpoint, source=source
        )
        self.net = net.to(device).eval()

    def _vector(self, vec: Any) -> torch.Tensor:
        return torch.as_tensor(vec).float().reshape(-1)

    def _stacked(self, vectors: list[Any]) -> torch.Tensor:
        return torch.stack(vectors).to(self.device)  # (L, D)

    def neighbourhood_levels(self) -> tuple[tuple[int, int], ...] | None:
        """What :func:`afford_logs.geometry.neighbours.cloud_structure` needs to compute this
        network's neighbourhoods of a cloud away from it (infer's geometry worker), or None
        where it computes its own otherwise (other backbones; CUDA, on the device)."""
        levels = getattr(self.net.backbone, "neighbourhood_levels", None)
        if levels is None or torch.device(self.device).type != "cpu":
            return None
        return levels()  # type: ignore[no-any-return]

    def predict(
        self,
        points: NDArray[np.float32],
        labels: Sequence[str],
        *,
        fps_sorted: bool = False,
        structures: Sequence[dict[str, NDArray[Any]]] | None = None,
    ) -> NDArray[np.float32]:
        """Return (B, N, L) probabilities (softmax over ``labels``) for ``points`` (B, N, 3).

        ``points`` are normalised like the training data. ``fps_sorted=True`` skips the FPS
        ordering when each cloud already comes in ``fpsample.fps_sampling`` order.
        ``structures``: each cloud's neighbourhoods, computed beforehand (see
        :meth:`neighbourhood_levels`; FPS-sorted clouds only); the same output.
        """
        pts, labels = self._checked(points, labels, fps_sorted, structures)
        text = self.embed(labels)
        out = np.empty((pts.shape[0], pts.shape[1], len(labels)), dtype=np.float32)
        for start, order, sorted_pts in self._chunks(pts, fps_sorted):
            st = None
            if structures is not None:
                from afford_logs.geometry.neighbours import stack_structures

                arrays = stack_structures(structures[start : start + len(order)])
                st = {k: torch.from_numpy(a).to(self.device) for k, a in arrays.items()}
            with torch.inference_mode():
                xyz = torch.from_numpy(sorted_pts).to(self.device)
                log_probs = self.net.log_probs(xyz, text, fps_sorted=True, structure=st)
                probs = log_probs.exp().float().cpu().numpy()
            np.put_along_axis(out[start : start + len(order)], order[..., None], probs, axis=1)
        return out


def load_predictor(
    path: str | Path | None = None,
    *,
    device: str = "cpu",
    clip_checkpoint: str | Path | None = None,
) -> Predictor:
    """Load a predictor from a checkpoint (None: the shipped default); CheckpointError if bad."""
    if path is None:
        path = default_checkpoint_path()
        if not path.is_file():
            raise CheckpointError(
                f"no default model shipped yet ({DEFAULT_CHECKPOINT} is missing from "
                "afford_logs/weights/): pass a checkpoint written by `afford-logs train` with --model"
            )
    net, obj = load_network(
        path,
        kind="affordance",
        wrong_kind="; predictions need one from `afford-logs train student` or `train baseline`",
    )
    assert isinstance(net, AffordanceNet)
    torch_device(device)  # ConfigError before any work when the device is not there
    return Predictor(
        net=net, checkpoint=obj, device=device, clip_checkpoint=clip_checkpoint, source=str(path)
    )
