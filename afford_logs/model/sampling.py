"""FPS ordering of batches of input clouds (data pipeline side; numpy + the C++ ``fpsample``).

The backbones take clouds in "FPS order": the first ``m`` points are the farthest point sample
of size ``m`` (a greedy FPS selection order has this property for every prefix), so a network
takes its level centres as prefixes instead of sampling in the forward pass. Ordering a 2048
point cloud for 512 centres costs about 2.5 ms in C++; training orders every cloud once. The
ordering of one cloud is :func:`afford_logs.geometry.sample.fps_order`, the same that orders
the samples of recorded objects (one implementation, in the lower layer).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from afford_logs.geometry.sample import FPS_PREFIX, fps_order

__all__ = ["FPS_PREFIX", "fps_order", "fps_order_batch"]


def fps_order_batch(points: NDArray[np.float32], n: int = FPS_PREFIX) -> NDArray[np.int64]:
    """Return (B, N) permutations, :func:`fps_order` per cloud of ``points`` (B, N, 3)."""
    return (
        np.stack([fps_order(p, n) for p in points]) if len(points) else np.zeros((0, 0), np.int64)
    )
