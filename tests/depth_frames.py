"""Test helper: a DepthFrame of the ``i``-th frame of a 30 frames/s stream, fields overridable."""

from __future__ import annotations

from typing import Any

import numpy as np

from afford_logs.types import DepthFrame, Intrinsics

#: 30 frames/s
PERIOD_NS = 33_333_333


def depth_frame(
    i: int,
    depth_m: np.ndarray,
    intrinsics: Intrinsics,
    *,
    stamp0_ns: int = 0,
    **fields: Any,
) -> DepthFrame:
    """Frame ``i``: header stamp ``stamp0_ns + i * PERIOD_NS``, log time ``i * PERIOD_NS``.

    ``fields``: any other DepthFrame field (colour, extrinsics, ground truth) or an override
    of the defaults (topic "", frame_id "cam", index ``i``, the two times).
    """
    header: dict[str, Any] = {
        "index": i,
        "topic": "",
        "frame_id": "cam",
        "stamp_ns": stamp0_ns + i * PERIOD_NS,
        "log_time_ns": i * PERIOD_NS,
    }
    return DepthFrame(depth_m=depth_m, intrinsics=intrinsics, **{**header, **fields})
