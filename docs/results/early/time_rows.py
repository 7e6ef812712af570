"""Time every row's checkpoint in one run: CPU ms per 2048-point cloud at batch 1 and 8.

    python docs/results/time_rows.py RUNS_DIR     # the folder holding the rows' .pt files

Prediction through ``load_predictor`` as ``infer`` does it (FPS ordering included, labels
cached), the fastest of 5 repeats per setting, torch's default threads.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import torch

from afford_logs.labels import AFFORDANCES
from afford_logs.model.predictor import load_predictor

ROWS = ("full_openad", "full_kd", "full_tpc", "full_kd_tpc", "full_openad_long", "full_openad_pn2")


def main() -> None:
    runs = Path(sys.argv[1])
    rng = np.random.default_rng(0)
    clouds = rng.normal(size=(8, 2048, 3)).astype(np.float32)
    clouds /= np.linalg.norm(clouds, axis=-1).max(axis=1)[:, None, None]
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads; ms per cloud")
    print(f"{'row':18s} {'params':>10s} {'b1':>8s} {'b8':>8s}")
    for row in ROWS:
        pred = load_predictor(runs / f"{row}.pt")
        params = sum(p.numel() for p in pred.net.parameters())
        pred.predict(clouds[:1], AFFORDANCES)  # warm-up, caches the label embeddings
        out = []
        for b in (1, 8):
            run = lambda b=b, pred=pred: pred.predict(clouds[:b], AFFORDANCES)  # noqa: E731
            best = min(_time(run) for _ in range(5))
            out.append(1000 * best / b)
        print(f"{row:18s} {params:10,d} {out[0]:8.1f} {out[1]:8.1f}")


def _time(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


if __name__ == "__main__":
    main()
