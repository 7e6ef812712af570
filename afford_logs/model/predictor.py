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

import time
from collections.abc import MutableMapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from afford_logs.errors import CheckpointError, LabelError
from afford_logs.geometry.crops import crop_object, map_to_points
from afford_logs.geometry.frame import object_rotation
from afford_logs.geometry.sample import NUM_POINTS
from afford_logs.model.network import AffordanceNet, load_network, torch_device
from afford_logs.model.sampling import FPS_PREFIX, fps_order_batch
from afford_logs.model.text import get_text_encoder
from afford_logs.types import ObjectCrop, Prediction, UpSource

DEFAULT_CHECKPOINT = "student_minilm.pt"
MAX_BATCH = 4  # clouds per forward: larger batches fall out of the CPU caches (slower per cloud)


def default_checkpoint_path() -> Path:
    """Return the path of the shipped default checkpoint (``afford_logs/weights/``)."""
    return Path(__file__).resolve().parents[1] / "weights" / DEFAULT_CHECKPOINT


class Predictor:
    """A loaded affordance network; see :func:`load_predictor`."""

    num_points: int = NUM_POINTS

    def __init__(
        self,
        *,
        net: AffordanceNet,
        checkpoint: dict[str, Any],
        device: str = "cpu",
        clip_checkpoint: str | Path | None = None,
        source: str = "checkpoint",
    ) -> None:
        self.net = net.to(device).eval()
        self.device = device
        self.labels_trained: tuple[str, ...] = tuple(checkpoint["labels"])
        self.text_encoder: str = str(checkpoint.get("text_encoder") or "minilm")
        self._clip_checkpoint = clip_checkpoint or checkpoint.get("text_checkpoint")
        self._source = source
        self._cache: dict[str, torch.Tensor] = {}
        emb = checkpoint.get("label_embeddings")
        if emb:
            for label, vec in zip(emb["labels"], emb["embeddings"], strict=True):
                self._cache[label] = vec.float()

    def embed(self, labels: Sequence[str]) -> torch.Tensor:
        """Return (L, D) text embeddings: cached ones from the checkpoint, others encoded now."""
        missing = [lab for lab in dict.fromkeys(labels) if lab not in self._cache]
        if missing:
            if self.text_encoder == "clip" and not self._clip_checkpoint:
                raise CheckpointError(
                    f"{self._source} uses the clip text encoder and {missing[0]!r} is not cached "
                    "in it: pass the CLIP checkpoint file (--clip-checkpoint)"
                )
            encoder = get_text_encoder(self.text_encoder, checkpoint=self._clip_checkpoint)
            for label, vec in zip(missing, encoder.encode(missing).cpu(), strict=True):
                self._cache[label] = vec
        return torch.stack([self._cache[lab] for lab in labels]).to(self.device)  # (L, D)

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
        if structures is not None and not fps_sorted:
            raise ValueError("precomputed structures need FPS-sorted clouds (fps_sorted=True)")
        labels = [str(lab) for lab in labels]
        if not labels:
            raise LabelError("no labels given: pass at least one label, e.g. 'grasp, none'")
        pts = np.asarray(points, dtype=np.float32)
        if pts.ndim == 2:
            pts = pts[None]
        if pts.ndim != 3 or pts.shape[-1] != 3 or pts.shape[1] == 0:
            raise ValueError(f"points must be (B, N, 3) with N > 0, got {pts.shape}")
        text = self.embed(labels)
        out = np.empty((pts.shape[0], pts.shape[1], len(labels)), dtype=np.float32)
        for start in range(0, pts.shape[0], MAX_BATCH):
            chunk = pts[start : start + MAX_BATCH]
            if fps_sorted:
                order = np.broadcast_to(np.arange(chunk.shape[1]), chunk.shape[:2])
            else:
                order = fps_order_batch(chunk, FPS_PREFIX)  # (b, N)
            sorted_pts = np.take_along_axis(chunk, order[..., None], axis=1)
            st = None
            if structures is not None:
                from afford_logs.geometry.neighbours import stack_structures

                arrays = stack_structures(structures[start : start + MAX_BATCH])
                st = {k: torch.from_numpy(a).to(self.device) for k, a in arrays.items()}
            with torch.inference_mode():
                xyz = torch.from_numpy(np.ascontiguousarray(sorted_pts)).to(self.device)
                log_probs = self.net.log_probs(xyz, text, fps_sorted=True, structure=st)
                probs = log_probs.exp().float().cpu().numpy()
            np.put_along_axis(out[start : start + len(chunk)], order[..., None], probs, axis=1)
        return out

    def predict_crops(
        self,
        crops: Sequence[ObjectCrop],
        labels: Sequence[str],
        *,
        timings: MutableMapping[str, float] | None = None,
    ) -> list[Prediction]:
        """Predict every point of each crop: one batched pass over the samples, then map back.

        ``timings``, when given, gets the forward pass's milliseconds added under ``model``
        and mapping back's under ``sample`` (the inverse of sampling).
        """
        query = tuple(str(lab) for lab in labels)
        t0 = time.perf_counter()
        if crops:
            batch = np.stack([c.normalised for c in crops])  # (B, S, 3), FPS order
            given = [c.structure for c in crops if c.structure is not None]
            structures = given if len(given) == len(crops) else None
            probs = self.predict(batch, query, fps_sorted=True, structures=structures)
        t1 = time.perf_counter()
        out = []
        for crop, p in zip(crops, probs if crops else (), strict=True):
            scores = map_to_points(crop, p)  # (K, L)
            out.append(
                Prediction(labels=query, crop=crop, scores=scores, label_ids=scores.argmax(axis=1))
            )
        if timings is not None:
            timings["model"] = timings.get("model", 0.0) + (t1 - t0) * 1e3
            timings["sample"] = timings.get("sample", 0.0) + (time.perf_counter() - t1) * 1e3
        return out

    def predict_points(
        self,
        points: NDArray[np.float32],
        labels: Sequence[str],
        *,
        up: Sequence[float] | NDArray[np.float64] = (0.0, 0.0, 1.0),
    ) -> Prediction:
        """Predict every point of one object's ``points`` (N, 3), as they are (any N, any scale).

        ``up`` (3,): the direction in the cloud's frame that points away from what the object
        stands on; the cloud is turned into the object frame with z = ``up`` and x the cloud's
        own z projected on the plane normal to it (for a cloud in a camera's optical frame its
        view direction, as ``infer`` does), or the cloud's x when ``up`` is within 10 degrees
        of its z: so the default (0, 0, 1) leaves a z-up cloud as it is. The cloud is sampled to
        :attr:`num_points` by farthest point sampling, normalised as in training, scored for
        ``labels``, and each point gets the scores of its nearest sample.
        """
        rotation = object_rotation(up=up, forward=(0.0, 0.0, 1.0), fallback=(1.0, 0.0, 0.0))
        crop = crop_object(
            np.asarray(points, np.float32),
            num_points=self.num_points,
            rotation=rotation,
            up_source=UpSource.GIVEN,
        )
        return self.predict_crops([crop], labels)[0]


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
