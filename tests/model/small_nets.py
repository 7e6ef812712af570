"""Test helper: random unit clouds and a small network of every backbone."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from afford_logs.model import backbones as bb
from afford_logs.model.sampling import fps_order_batch


def clouds(b: int, n: int = 2048, seed: int = 0, *, fps_sorted: bool = False) -> np.ndarray:
    """(b, n, 3) float32 Gaussian clouds, centred, in the unit ball; in FPS order if asked."""
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(b, n, 3)).astype(np.float32)
    pts -= pts.mean(axis=1, keepdims=True)
    pts /= np.linalg.norm(pts, axis=-1).max(axis=1)[:, None, None]
    if not fps_sorted:
        return pts
    order = fps_order_batch(pts)
    return np.ascontiguousarray(np.take_along_axis(pts, order[..., None], axis=1))


#: a small network of each backbone (and student aggregation), built fresh by each call
SMALL_NETS: dict[str, Callable[[], torch.nn.Module]] = {
    "student-edge": lambda: bb.StudentNet(bb.StudentConfig(out_dim=64, aggregation="edge")),
    "student-max": lambda: bb.StudentNet(bb.StudentConfig(out_dim=64, aggregation="max")),
    "teacher-wide": lambda: bb.TeacherNet(bb.TeacherConfig(num_classes=5, arch="wide")),
    "teacher-pn2": lambda: bb.TeacherNet(bb.TeacherConfig(num_classes=5)),
    "openkd": lambda: bb.PN2Msg(
        bb.PN2MsgConfig(out_dim=32, sa3_mlp=(64,), fp3_mlp=(32,), fp2_mlp=(32,), fp1_mlp=(32,))
    ),
}
