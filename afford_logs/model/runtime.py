"""What inference needs of a predictor, and which one to load (this module imports no torch).

Two predictors answer the same calls (:class:`PredictorBase`): the torch one
(:class:`afford_logs.model.predictor.Predictor`, every backbone and head, CPU or CUDA) and
the numpy one (:class:`afford_logs.model.numpy_student.NumpyPredictor`: the student with the
cosine head, on the CPU, from the checkpoint read without torch). :func:`load_inference_predictor`
gives the numpy one wherever it can run the checkpoint: a process that runs infer, or a
``batch`` worker, then never imports torch (1.5-2 s of every start-up here, the fixed cost a
fleet of short recordings pays per worker), unless a label is not cached in the checkpoint and
the text encoder has to run. Their outputs agree to float rounding (a test holds them to it).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator, MutableMapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.errors import CheckpointError, LabelError
from afford_logs.geometry.crops import crop_object, map_to_points
from afford_logs.geometry.frame import object_rotation
from afford_logs.geometry.sample import NUM_POINTS
from afford_logs.types import ObjectCrop, Prediction, UpSource

MAX_BATCH = 4  # clouds per forward: larger batches fall out of the CPU caches (slower per cloud)
RUNTIMES = ("auto", "numpy", "torch")
RUNTIME_ENV = "AFFORD_LOGS_RUNTIME"  # "torch" forces the torch predictor (debugging, A/B)
DEFAULT_CHECKPOINT = "student_minilm.pt"


def default_checkpoint_path() -> Path:
    """Return the path of the shipped default checkpoint (``afford_logs/weights/``)."""
    return Path(__file__).resolve().parents[1] / "weights" / DEFAULT_CHECKPOINT


class PredictorBase:
    """The calls infer and predict make of a predictor, and what both predictors share: the
    checkpoint's facts, its cached label embeddings, the text encoder for the others, the
    batching. Subclasses give ``predict``, ``neighbourhood_levels`` and how they keep a
    vector (``_vector``, ``_stacked``)."""

    num_points: int = NUM_POINTS
    runtime: str = "?"

    def __init__(
        self,
        *,
        checkpoint: dict[str, Any],
        device: str,
        clip_checkpoint: str | Path | None,
        source: str,
    ) -> None:
        self.device = device
        self.labels_trained: tuple[str, ...] = tuple(checkpoint["labels"])
        self.text_encoder: str = str(checkpoint.get("text_encoder") or "minilm")
        self._clip_checkpoint = clip_checkpoint or checkpoint.get("text_checkpoint")
        self._source = source
        self._cache: dict[str, Any] = {}
        emb = checkpoint.get("label_embeddings")
        if emb:
            self.add_embeddings(dict(zip(emb["labels"], emb["embeddings"], strict=True)))

    def _vector(self, vec: Any) -> Any:
        """One label's (D,) embedding as this predictor keeps it."""
        raise NotImplementedError

    def _stacked(self, vectors: list[Any]) -> Any:
        """(L, D) of kept vectors, as the forward pass takes them."""
        raise NotImplementedError

    def neighbourhood_levels(self) -> tuple[tuple[int, int], ...] | None:
        raise NotImplementedError

    def predict(
        self,
        points: NDArray[np.float32],
        labels: Sequence[str],
        *,
        fps_sorted: bool = False,
        structures: Sequence[dict[str, NDArray[Any]]] | None = None,
    ) -> NDArray[np.float32]:
        raise NotImplementedError

    def embed(self, labels: Sequence[str]) -> Any:
        """Return (L, D) text embeddings: cached ones from the checkpoint, others encoded now
        (the text encoder runs on torch: a label the checkpoint does not cache loads it)."""
        missing = self.missing(labels)
        if missing:
            if self.text_encoder == "clip" and not self._clip_checkpoint:
                raise CheckpointError(
                    f"{self._source} uses the clip text encoder and {missing[0]!r} is not cached "
                    "in it: pass the CLIP checkpoint file (--clip-checkpoint)"
                )
            from afford_logs.model.text import get_text_encoder

            encoder = get_text_encoder(self.text_encoder, checkpoint=self._clip_checkpoint)
            self.add_embeddings(dict(zip(missing, encoder.encode(missing).cpu(), strict=True)))
        return self._stacked([self._cache[str(lab)] for lab in labels])

    def missing(self, labels: Sequence[str]) -> list[str]:
        """The labels (once each) whose embeddings are neither cached nor added yet."""
        return [lab for lab in dict.fromkeys(str(lab) for lab in labels) if lab not in self._cache]

    def add_embeddings(self, embeddings: dict[str, Any]) -> None:
        """Take text embeddings encoded elsewhere (``batch``'s driver), label -> (D,) vector."""
        for label, vec in embeddings.items():
            self._cache[str(label)] = self._vector(vec)

    @staticmethod
    def _chunks(
        pts: NDArray[np.float32], fps_sorted: bool
    ) -> Iterator[tuple[int, NDArray[np.int64], NDArray[np.float32]]]:
        """(first cloud, order (b, N), the clouds in FPS order (b, N, 3)) per batch of at most
        MAX_BATCH clouds of ``pts`` (B, N, 3); ``fps_sorted``: they are in that order already."""
        from afford_logs.model.sampling import FPS_PREFIX, fps_order_batch

        for start in range(0, pts.shape[0], MAX_BATCH):
            chunk = pts[start : start + MAX_BATCH]
            if fps_sorted:
                order = np.broadcast_to(np.arange(chunk.shape[1]), chunk.shape[:2])
            else:
                order = fps_order_batch(chunk, FPS_PREFIX)  # (b, N)
            yield start, order, np.ascontiguousarray(np.take_along_axis(chunk, order[..., None], 1))

    @staticmethod
    def _checked(
        points: NDArray[np.float32],
        labels: Sequence[str],
        fps_sorted: bool,
        structures: Sequence[dict[str, NDArray[Any]]] | None,
    ) -> tuple[NDArray[np.float32], list[str]]:
        """(points as (B, N, 3) float32, labels as str): ``predict``'s checks."""
        if structures is not None and not fps_sorted:
            raise ValueError("precomputed structures need FPS-sorted clouds (fps_sorted=True)")
        query = [str(lab) for lab in labels]
        if not query:
            raise LabelError("no labels given: pass at least one label, e.g. 'grasp, none'")
        pts = np.asarray(points, dtype=np.float32)
        if pts.ndim == 2:
            pts = pts[None]
        if pts.ndim != 3 or pts.shape[-1] != 3 or pts.shape[1] == 0:
            raise ValueError(f"points must be (B, N, 3) with N > 0, got {pts.shape}")
        return pts, query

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


def load_inference_predictor(
    path: str | Path | None = None,
    *,
    device: str = "cpu",
    clip_checkpoint: str | Path | None = None,
    runtime: str = "auto",
) -> PredictorBase:
    """The predictor for infer, batch and predict: the numpy one where it runs the checkpoint
    (``runtime`` "auto" or "numpy", the CPU, the student backbone with the cosine head), else
    the torch one (``load_predictor``'s; "numpy" then raises CheckpointError). The environment
    variable ``AFFORD_LOGS_RUNTIME=torch`` makes "auto" load the torch one."""
    from afford_logs.errors import ConfigError

    if runtime not in RUNTIMES:
        raise ConfigError(f"runtime {runtime!r}: use one of {', '.join(RUNTIMES)}")
    if runtime == "auto" and os.environ.get(RUNTIME_ENV, "").strip().lower() == "torch":
        runtime = "torch"
    if runtime != "torch" and device == "cpu":
        from afford_logs.model.numpy_student import load_numpy_predictor

        found, why = load_numpy_predictor(path, clip_checkpoint=clip_checkpoint)
        if found is not None:
            return found
        if runtime == "numpy":
            raise CheckpointError(
                f"the numpy runtime cannot run {path or 'the default model'}: {why}"
            )
    elif runtime == "numpy":
        raise ConfigError(f"--device {device}: the numpy runtime runs on the CPU only")
    from afford_logs.model.predictor import load_predictor

    return load_predictor(path, device=device, clip_checkpoint=clip_checkpoint)
