"""Camera parameters as the layouts store them: CameraInfo (ROS 1 ``K`` / ROS 2 ``k``), SDK 2.58
``key=value;`` strings, SDK extrinsics strings; and re-encoding a tolerantly parsed Image."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.io.ros import ImageMsg, Ros1ToRos2
from afford_logs.types import Intrinsics


def parse_kv(text: str) -> dict[str, str]:
    """Split an SDK 2.58 ``key=value;key=value`` payload into a dict."""
    out = {}
    for part in text.split(";"):
        if "=" in part:
            key, value = part.split("=", 1)
            out[key.strip()] = value.strip()
    return out


def intrinsics_from_camera_info(msg: Any) -> Intrinsics | None:
    """Return intrinsics from a ROS 1 (``K``, ``P``) or ROS 2 (``k``, ``p``) CameraInfo.

    K first (the SDK fills only K), P when K is zero; None when neither holds a focal length.
    """
    k = np.asarray(getattr(msg, "k", None) if hasattr(msg, "k") else msg.K, dtype=np.float64)
    p_raw = getattr(msg, "p", None) if hasattr(msg, "p") else getattr(msg, "P", None)
    p = np.asarray(p_raw if p_raw is not None else np.zeros(12), dtype=np.float64)
    d = getattr(msg, "d", None) if hasattr(msg, "d") else getattr(msg, "D", ())
    if k.size == 9 and k[0] > 0 and k[4] > 0:
        fx, fy, cx, cy = k[0], k[4], k[2], k[5]
    elif p.size == 12 and p[0] > 0 and p[5] > 0:
        fx, fy, cx, cy = p[0], p[5], p[2], p[6]
    else:
        return None
    return Intrinsics(
        width=int(msg.width),
        height=int(msg.height),
        fx=float(fx),
        fy=float(fy),
        cx=float(cx),
        cy=float(cy),
        distortion_model=str(msg.distortion_model or "plumb_bob"),
        distortion=tuple(float(x) for x in np.asarray(d, dtype=np.float64)),
    )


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
    T = np.eye(4)
    T[:3, :3] = rot.reshape(3, 3).T  # rs2_extrinsics rotation is column-major
    T[:3, 3] = trans
    return T


def image_cdr(conv: Ros1ToRos2, img: ImageMsg) -> bytes:
    """Return the ROS 2 CDR of an Image parsed by :func:`afford_logs.io.ros.parse_ros1_image`."""
    t = conv.dst.types
    msg = t["sensor_msgs/msg/Image"](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](
                sec=img.stamp_ns // 1_000_000_000, nanosec=img.stamp_ns % 1_000_000_000
            ),
            frame_id=img.frame_id,
        ),
        height=img.height,
        width=img.width,
        encoding=img.encoding,
        is_bigendian=int(img.is_bigendian),
        step=img.step,
        data=img.data,
    )
    return bytes(conv.dst.serialize_cdr(msg, "sensor_msgs/msg/Image"))
