"""The student's inference in numpy: the shipped model's forward pass without torch.

:class:`NumpyStudent` is :meth:`afford_logs.model.network.AffordanceNet.log_probs` of the
student backbone (:mod:`afford_logs.model.student`, both aggregations) and the cosine head, in
eval mode on FPS-ordered clouds: the same folding (every BatchNorm into the linear layer
before it where the algebra allows, the decoder's first layer split over its inputs, the output
layer into the head), the same gathers, in float32 with numpy's BLAS. Weights come from the
checkpoint read without torch (:mod:`afford_logs.model.torch_file`); the neighbourhoods from
:func:`afford_logs.geometry.neighbours.cloud_structure`, as the torch student takes them at
inference. Outputs agree with torch's to float rounding (tests/model/test_numpy_student.py:
probabilities to 2e-5, the shipped model and checkpoints with perturbed BatchNorms).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.errors import CheckpointError
from afford_logs.model.runtime import PredictorBase

F32 = np.float32
BN_EPS = 1e-5  # torch.nn.BatchNorm1d's default, which every BatchNorm of the student keeps
FORMAT = "afford-logs"  # afford_logs.model.network.FORMAT (that module imports torch)

Array = NDArray[Any]


def _affine(state: dict[str, Array], name: str) -> tuple[Array, Array]:
    """(scale, shift) of eval-mode BatchNorm ``name``: ``bn(x) = x * scale + shift``."""
    var, mean = state[f"{name}.running_var"], state[f"{name}.running_mean"]
    scale = (F32(1) / np.sqrt(var + F32(BN_EPS))).astype(F32)
    if f"{name}.weight" in state:
        scale = scale * state[f"{name}.weight"]
    shift = -mean * scale
    if f"{name}.bias" in state:
        shift = shift + state[f"{name}.bias"]
    return scale.astype(F32), shift.astype(F32)


def _folded(state: dict[str, Array], linear: str, norm: str) -> tuple[Array, Array]:
    """(W.T (in, out) with the BatchNorm's scale in it, shift (out,)) of linear + BatchNorm."""
    scale, shift = _affine(state, norm)
    return np.ascontiguousarray((state[f"{linear}.weight"] * scale[:, None]).T), shift


def _row_mlp(
    state: dict[str, Array], prefix: str, count: int, *, first: int = 0
) -> list[tuple[Array, Array]]:
    """A ``_RowMLP``'s folded layers ``first`` to ``count`` (the ones before ran elsewhere)."""
    return [
        _folded(state, f"{prefix}.linears.{i}", f"{prefix}.norms.{i}") for i in range(first, count)
    ]


def _run_rows(h: Array, layers: Sequence[tuple[Array, Array]]) -> Array:
    """``h`` (..., C) through folded linear + ReLU layers."""
    for weight, shift in layers:
        h = h @ weight
        h += shift
        np.maximum(h, 0, out=h)
    return h


def _flat(idx: Array, n: int) -> Array:
    """Rows ``idx`` (B, ...) into each cloud's n rows -> rows of the flattened (B * n) batch."""
    b = idx.shape[0]
    return idx + (np.arange(b, dtype=np.int64) * n).reshape(b, *([1] * (idx.ndim - 1)))


def _gather_max(feats: Array, idx: Array) -> Array:
    """Max of ``feats`` (B, N, C) over the neighbour lists ``idx`` (B, S, K) -> (B, S, C),
    one gather per neighbour rank folded into a running maximum (as the torch student)."""
    b, n, c = feats.shape
    rows = feats.reshape(b * n, c)
    ranks = np.ascontiguousarray(_flat(idx, n).reshape(-1, idx.shape[-1]).T)  # (K, B * S)
    out = np.take(rows, ranks[0], axis=0)
    buf = np.empty_like(out)
    for k in range(1, len(ranks)):
        # mode="clip": numpy buffers a take into ``out`` in the default mode (2-3x slower);
        # the rows are in range
        np.take(rows, ranks[k], axis=0, out=buf, mode="clip")
        np.maximum(out, buf, out=out)
    return out.reshape(b, idx.shape[1], c)


def _interpolate(feats: Array, idx: Array, w: Array) -> Array:
    """``sum_j w_j feats[idx_j]``: ``feats`` (B, S, C), ``idx`` / ``w`` (B, N, k) -> (B, N, C).

    One gather of the (B * N * k) rows, weighed and summed over j by one ``einsum``: 1.3x
    faster than k gathers and sums (scipy's sparse product would be 1.5x faster again, but
    infer does not import scipy: 0.3-0.4 s of every start-up for about 1 ms a frame).
    """
    b, s, c = feats.shape
    n, k = idx.shape[1], idx.shape[-1]
    rows = np.take(feats.reshape(b * s, c), _flat(idx, s).reshape(-1), axis=0)
    out = np.einsum("mk,mkc->mc", w.reshape(b * n, k), rows.reshape(b * n, k, c))
    return out.reshape(b, n, c)


class _Level:
    """One set-abstraction level in eval mode (``edge`` or ``max`` aggregation)."""

    def __init__(self, state: dict[str, Array], prefix: str, aggregation: str, depth: int) -> None:
        self.aggregation = aggregation
        if aggregation == "edge":  # the BatchNorm folds into the three first-layer weights
            scale, self.shift = _affine(state, f"{prefix}.bn0")
            self.w_nbr, self.w_ctr, self.w_pos = (
                np.ascontiguousarray((state[f"{prefix}.{w}.weight"] * scale[:, None]).T)
                for w in ("w_nbr", "w_ctr", "w_pos")
            )
        elif aggregation == "max":  # the max sits between the linear map and the BatchNorm
            self.scale, self.shift = _affine(state, f"{prefix}.bn0")
            self.w_nbr, self.w_ctr, self.w_pos = (
                np.ascontiguousarray(state[f"{prefix}.{w}.weight"].T)
                for w in ("w_nbr", "w_ctr", "w_pos")
            )
        else:
            raise CheckpointError(f"student aggregation {aggregation!r} is not edge or max")
        self.rest = _row_mlp(state, f"{prefix}.rest", depth - 1)

    def __call__(self, xyz: Array, feats: Array, n_centres: int, idx: Array) -> Array:
        """``xyz`` (B, N, 3), ``feats`` (B, N, C), ``idx`` (B, S, K) into N -> (B, S, C')."""
        # edge: max_k (W_n f_j + W_p (p_j - p_i)) + W_c f_i + shift, the BatchNorm's scale in
        # the weights, is max_k (W_n f_j + W_p p_j) - W_p p_i + W_c f_i + shift: the max runs
        # over one gathered per-point map, as for max (the same values to float rounding as
        # the torch student's (B, S, K, H) gather, in a third of its time here)
        pos = xyz @ self.w_pos  # (B, N, H)
        pooled = _gather_max(feats @ self.w_nbr + pos, idx)  # (B, S, H)
        h = pooled - pos[:, :n_centres] + feats[:, :n_centres] @ self.w_ctr
        if self.aggregation == "max":  # the max sits between the linear map and the BN
            h *= self.scale
        h += self.shift
        np.maximum(h, 0, out=h)  # relu and max commute
        return _run_rows(h, self.rest)


class NumpyStudent:
    """The student + cosine head's ``log_probs`` in numpy (see the module docstring)."""

    def __init__(self, config: dict[str, Any], state: dict[str, Array]) -> None:
        st = {k.removeprefix("backbone."): v for k, v in state.items() if k.startswith("backbone.")}
        try:
            self.levels_cfg = tuple(
                (int(npoint), int(k), tuple(int(w) for w in mlp))
                for npoint, k, mlp in config["levels"]
            )
            aggregation = str(config.get("aggregation", "edge"))
            self.use_global = bool(config.get("use_global", True))
            fp = tuple(tuple(int(w) for w in widths) for widths in config["fp"])
            self.stem = _row_mlp(st, "stem", len(config["stem"]))
            self.levels = [
                _Level(st, f"levels.{i}", aggregation, len(mlp))
                for i, (_, _, mlp) in enumerate(self.levels_cfg)
            ]
            self.fps = []
            for i, widths in enumerate(fp):
                weight, shift = _folded(st, f"fps.{i}.linears.0", f"fps.{i}.norms.0")
                rest = _row_mlp(st, f"fps.{i}", len(widths), first=1)
                self.fps.append((weight, shift, rest))
            scale, shift = _affine(st, "out_bn")
            self.out_w = (st["out.weight"] * scale[:, None]).astype(F32)  # (D, C)
            self.out_b = (st["out.bias"] * scale + shift).astype(F32)  # (D,)
            self.logit_scale = F32(state["head.logit_scale"])
        except (KeyError, TypeError, ValueError) as err:
            raise CheckpointError(f"not a student checkpoint this runtime reads ({err})") from err
        # the folded head's products (see AffordanceNet.log_probs)
        self.out_gram = np.ascontiguousarray(self.out_w.T @ self.out_w)  # (C, C)
        self.out_wb = self.out_w.T @ self.out_b  # (C,)
        self.out_bb = F32(self.out_b @ self.out_b)

    def neighbourhood_levels(self) -> tuple[tuple[int, int], ...]:
        return tuple((npoint, k) for npoint, k, _ in self.levels_cfg)

    def point_features(self, xyz: Array, st: dict[str, Array]) -> Array:
        """(B, N, C) decoder features of FPS-ordered clouds ``xyz`` (B, N, 3)."""
        level_xyz = [xyz]
        level_feats = [_run_rows(xyz, self.stem)]
        for i, level in enumerate(self.levels):
            idx = st[f"knn{i}"]
            s = idx.shape[1]
            level_feats.append(level(level_xyz[-1], level_feats[-1], s, idx))
            level_xyz.append(level_xyz[-1][:, :s])
        up = level_feats[-1]
        glob = up.max(axis=1, keepdims=True) if self.use_global else None  # (B, 1, C)
        for i, (weight, shift, rest) in enumerate(self.fps):
            lvl = len(self.levels) - i
            skip = level_feats[lvl - 1]
            cu, cs = up.shape[-1], skip.shape[-1]
            coarse = up @ weight[:cu]  # (B, S, H): the first layer on the coarse rows
            h = skip @ weight[cu : cu + cs]
            h += shift
            h += _interpolate(coarse, st[f"up{i}.idx"], st[f"up{i}.w"])
            if glob is not None and i == 0:
                h += glob @ weight[cu + cs :]
            np.maximum(h, 0, out=h)
            up = _run_rows(h, rest)
        return up

    def probabilities(self, xyz: Array, text: Array, st: dict[str, Array]) -> Array:
        """(B, N, L) softmax over the labels' cosine scores; ``text`` (L, D) embeddings."""
        f = self.point_features(xyz, st)  # (B, N, C)
        norm = np.sqrt((text * text).sum(-1, keepdims=True)).clip(min=1e-12)
        t = (text / norm).astype(F32)  # (L, D), as F.normalize
        dots = f @ (self.out_w.T @ t.T) + self.out_b @ t.T  # (B, N, L)
        square = ((f @ self.out_gram) * f).sum(-1) + 2 * (f @ self.out_wb) + self.out_bb
        logits = dots * (self.logit_scale / np.sqrt(square.clip(min=1e-24)))[..., None]
        logits -= logits.max(axis=-1, keepdims=True)
        np.exp(logits, out=logits)
        logits /= logits.sum(axis=-1, keepdims=True)
        return logits.astype(F32, copy=False)


class NumpyPredictor(PredictorBase):
    """:class:`afford_logs.model.predictor.Predictor`'s inference calls, in numpy."""

    runtime = "numpy"

    def __init__(
        self,
        *,
        net: NumpyStudent,
        checkpoint: dict[str, Any],
        clip_checkpoint: str | Path | None = None,
        source: str = "checkpoint",
    ) -> None:
        super().__init__(
            checkpoint=checkpoint, device="cpu", clip_checkpoint=clip_checkpoint, source=source
        )
        self.net = net

    def _vector(self, vec: Any) -> Array:
        return np.asarray(vec, F32).reshape(-1)

    def _stacked(self, vectors: list[Any]) -> Array:
        return np.stack(vectors)

    def neighbourhood_levels(self) -> tuple[tuple[int, int], ...]:
        return self.net.neighbourhood_levels()

    def predict(
        self,
        points: NDArray[np.float32],
        labels: Sequence[str],
        *,
        fps_sorted: bool = False,
        structures: Sequence[dict[str, NDArray[Any]]] | None = None,
    ) -> NDArray[np.float32]:
        """Return (B, N, L) probabilities for ``points`` (B, N, 3), as ``Predictor.predict``."""
        from afford_logs.geometry.neighbours import cloud_structure, stack_structures

        pts, query = self._checked(points, labels, fps_sorted, structures)
        text = self.embed(query)
        levels = self.neighbourhood_levels()
        out = np.empty((pts.shape[0], pts.shape[1], len(query)), dtype=F32)
        for start, order, xyz in self._chunks(pts, fps_sorted):
            if structures is not None:
                given = list(structures[start : start + len(order)])
            else:
                given = [cloud_structure(cloud, levels) for cloud in xyz]
            probs = self.net.probabilities(xyz, text, stack_structures(given))
            np.put_along_axis(out[start : start + len(order)], order[..., None], probs, axis=1)
        return out


def load_numpy_predictor(
    path: str | Path | None, *, clip_checkpoint: str | Path | None = None
) -> tuple[NumpyPredictor | None, str]:
    """(the numpy predictor of checkpoint ``path`` (None: the shipped one), "") or (None, why
    not): a file torch must read, another kind, backbone or head. Nothing is raised for those:
    the torch loader then reads the file and gives its own errors."""
    from afford_logs.model.runtime import default_checkpoint_path
    from afford_logs.model.torch_file import UnsupportedTorchFile, read_torch_file

    file = Path(path) if path is not None else default_checkpoint_path()
    if not file.is_file():
        return None, "no such file"
    try:
        obj = read_torch_file(file)
    except (UnsupportedTorchFile, OSError) as err:
        return None, f"not a file this reader takes ({err})"
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        return None, "not an afford-logs checkpoint"
    if obj.get("kind") != "affordance" or not isinstance(obj.get("config"), dict):
        return None, f"a {obj.get('kind')!r} checkpoint, not an affordance model"
    config = obj["config"]
    if config.get("backbone") != "student" or config.get("head") != "cosine":
        return None, (
            f"backbone {config.get('backbone')!r} with head {config.get('head')!r} (the numpy "
            "runtime runs the student with the cosine head)"
        )
    state = obj.get("model")
    if not isinstance(state, dict) or not all(isinstance(v, np.ndarray) for v in state.values()):
        return None, "its weights are not plain tensors"
    try:
        net = NumpyStudent(dict(config.get("backbone_config") or {}), state)
        predictor = NumpyPredictor(
            net=net, checkpoint=obj, clip_checkpoint=clip_checkpoint, source=str(file)
        )
    except (CheckpointError, KeyError, TypeError, ValueError) as err:
        return None, str(err)
    return predictor, ""
