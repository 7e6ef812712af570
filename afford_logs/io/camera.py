"""Camera parameters as the RealSense tools store them, both ways.

SDK 2.58 ``.db3`` recordings hold intrinsics and extrinsics as ``key=value;`` strings; the SDK
and realsense-ros ``Extrinsics`` messages store a rotation column-major (``rs2_extrinsics``).
CameraInfo messages are read and built in :mod:`afford_logs.io.ros_msgs`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from afford_logs.types import Intrinsics

#: the distortion model the SDK names an undistorted (rectified) stream
SDK_UNDISTORTED = "Brown Conrady"


def parse_kv(text: str) -> dict[str, str]:
    """Split an SDK 2.58 ``key=value;key=value`` payload into a dict."""
    out = {}
    for part in text.split(";"):
        if "=" in part:
            key, value = part.split("=", 1)
            out[key.strip()] = value.strip()
    return out


def matrix_from_rs_extrinsics(
    rotation: Sequence[float] | NDArray[np.float64],
    translation: Sequence[float] | NDArray[np.float64],
) -> NDArray[np.float64]:
    """Return the 4x4 of an ``rs2_extrinsics`` (rotation 9 values column-major, translation 3)."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(rotation, dtype=np.float64).reshape(3, 3).T
    T[:3, 3] = np.asarray(translation, dtype=np.float64)
    return T


def rs_extrinsics_of(T: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return (rotation (9,) column-major, translation (3,)) of a 4x4, as ``rs2_extrinsics``."""
    T = np.asarray(T, dtype=np.float64)
    return T[:3, :3].T.ravel().copy(), T[:3, 3].copy()


def intrinsics_from_sdk_string(text: str) -> Intrinsics | None:
    """Return intrinsics from an SDK 2.58 ``width=..;height=..;fx=..;ppx=..;fy=..;ppy=..`` string."""
    kv = parse_kv(text)
    try:
        coeffs = tuple(float(x) for x in kv.get("coeffs", "").split(",") if x.strip())
        intr = Intrinsics(
            width=int(float(kv["width"])),
            height=int(float(kv["height"])),
            fx=float(kv["fx"]),
            fy=float(kv["fy"]),
            cx=float(kv["ppx"]),
            cy=float(kv["ppy"]),
            distortion_model=kv.get("model", "plumb_bob") or "plumb_bob",
            distortion=coeffs,
        )
    except (KeyError, ValueError):
        return None
    return intr if intr.fx > 0 and intr.fy > 0 else None


def sdk_intrinsics_string(intr: Intrinsics) -> str:
    """Return the SDK 2.58 ``key=value;`` string of ``intr`` (inverse of the reader above)."""
    coeffs = ",".join(repr(float(c)) for c in (intr.distortion or (0.0,) * 5))
    model = SDK_UNDISTORTED if intr.distortion_model in ("plumb_bob", "") else intr.distortion_model
    return (
        f"width={intr.width};height={intr.height};fx={intr.fx!r};ppx={intr.cx!r};"
        f"fy={intr.fy!r};ppy={intr.cy!r};model={model};coeffs={coeffs}"
    )


def sdk_intrinsics(intr: Intrinsics) -> Intrinsics:
    """Return ``intr`` as the SDK names it: plumb_bob without distortion is Brown Conrady."""
    if intr.distortion_model in ("plumb_bob", "") and not any(intr.distortion):
        return replace(intr, distortion_model=SDK_UNDISTORTED, distortion=(0.0,) * 5)
    return intr


def extrinsics_from_sdk_string(text: str) -> NDArray[np.float64] | None:
    """Return the 4x4 of an SDK 2.58 ``rotation=r0,..,r8;translation=t0,t1,t2`` string."""
    kv = parse_kv(text)
    try:
        rot = np.array([float(x) for x in kv["rotation"].split(",")], dtype=np.float64)
        trans = np.array([float(x) for x in kv["translation"].split(",")], dtype=np.float64)
    except (KeyError, ValueError):
        return None
    if rot.size != 9 or trans.size != 3:
        return None
    return matrix_from_rs_extrinsics(rot, trans)


def sdk_extrinsics_string(T: NDArray[np.float64]) -> str:
    """Return the SDK 2.58 string of a 4x4 (inverse of :func:`extrinsics_from_sdk_string`)."""
    rotation, translation = rs_extrinsics_of(T)
    rot = ",".join(f"{v:.6f}" for v in rotation)
    trans = ",".join(f"{v:.6f}" for v in translation)
    return f"rotation={rot};translation={trans}"
