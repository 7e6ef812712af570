"""Headless Chromium for the browser tests: find it, drive it with playwright, read screenshots.

Chromium is the system package (Debian's ``chromium``), driven by playwright from PyPI with
``executable_path`` set to it: playwright's own browser download needs the internet. Rerun's web
viewer draws with WebGL; in a headless browser without a GPU, swiftshader (ANGLE's software
renderer) does it, and the viewer says "Software rasterizer".
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")
CHROMIUM_FLAGS = [
    "--no-sandbox",  # root in a container: the setuid sandbox cannot start
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",  # WebGL on the software renderer (no GPU here)
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def find_chromium() -> tuple[str | None, str]:
    """Return (path of a Chromium binary, "") or (None, why the browser tests skip)."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return None, "playwright is not installed (pip install -e '.[dev]', or make e2e)"
    named = os.environ.get("CHROMIUM")
    if named:
        return (named, "") if Path(named).is_file() else (None, f"CHROMIUM={named} is not a file")
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found:
            return found, ""
    return None, "no Chromium on PATH (make e2e installs Debian's chromium package)"


def free_port() -> int:
    """Return a TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def browser_page(executable: str, *, width: int = 1600, height: int = 900) -> Iterator[Any]:
    """Yield a playwright page of a fresh headless Chromium (its own profile folder)."""
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory(prefix="afford-e2e-chromium-") as profile:
        with sync_playwright() as pw:
            context = pw.chromium.launch_persistent_context(
                profile,
                executable_path=executable,
                headless=True,
                args=CHROMIUM_FLAGS,
                viewport={"width": width, "height": height},
            )
            try:
                page = context.pages[0] if context.pages else context.new_page()
                yield page
            finally:
                context.close()


def screenshot_rgb(page: Any, path: Path, *, timeout_s: float = 30.0) -> NDArray[np.uint8] | None:
    """Take a screenshot of the page into ``path`` (PNG) and return it as (H, W, 3) uint8.

    None when the page did not deliver a frame within ``timeout_s``: while the wasm viewer
    decodes a recording its thread is busy, and on a loaded machine that outlasts a screenshot.
    """
    from PIL import Image
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    try:
        page.screenshot(path=str(path), timeout=timeout_s * 1e3)
    except PlaywrightTimeout:
        return None
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


def poll_screenshots(
    page: Any,
    path: Path,
    *,
    done: Callable[[NDArray[np.uint8]], bool],
    timeout_s: float,
    every_s: float = 2.0,
) -> tuple[NDArray[np.uint8], bool, float]:
    """Screenshot every ``every_s`` until ``done(image)`` or ``timeout_s``.

    Returns (last image (H, W, 3), whether ``done`` held, seconds waited). The wasm viewer takes
    tens of seconds on two busy cores before it draws the data, and how long varies: polling
    ends as soon as it is there instead of sleeping for the worst case.
    """
    start = time.monotonic()
    image = np.zeros((1, 1, 3), np.uint8)
    while True:
        left = timeout_s - (time.monotonic() - start)
        shot = screenshot_rgb(page, path, timeout_s=max(5.0, left))
        if shot is not None:
            image = shot
            if done(image):
                return image, True, time.monotonic() - start
        if time.monotonic() - start > timeout_s:
            return image, False, time.monotonic() - start
        time.sleep(every_s)


def rgb_to_hsv(rgb: NDArray[np.uint8]) -> NDArray[np.float32]:
    """(..., 3) uint8 -> (..., 3) float32 hue in degrees [0, 360), saturation and value in [0, 1]."""
    c = rgb.astype(np.float32) / 255.0
    mx, mn = c.max(axis=-1), c.min(axis=-1)
    delta = mx - mn
    r, g, b = c[..., 0], c[..., 1], c[..., 2]
    safe = np.where(delta > 0, delta, 1.0)
    hue = np.select(
        [mx == r, mx == g],
        [((g - b) / safe) % 6.0, (b - r) / safe + 2.0],
        (r - g) / safe + 4.0,
    )
    hue = np.where(delta > 0, hue * 60.0, 0.0)
    sat = np.where(mx > 0, delta / np.where(mx > 0, mx, 1.0), 0.0)
    return np.stack([hue, sat, mx], axis=-1).astype(np.float32)


def count_label_pixels(
    rgb: NDArray[np.uint8],
    colors: dict[str, tuple[int, int, int]],
    *,
    max_hue_deg: float = 30.0,
    min_saturation: float = 0.35,
    min_value: float = 0.25,
) -> dict[str, int]:
    """Count the pixels of ``rgb`` (H, W, 3) nearest in hue to each label colour.

    Rerun shades the points as spheres and a box's translucent fill tints what is inside it, so
    a pixel rarely has the exact label colour; its hue survives. Each saturated pixel goes to the
    label whose colour is nearest in hue, if within ``max_hue_deg``. Grey colours (``none``, the
    raw cloud) have no hue and are not counted.
    """
    hsv = rgb_to_hsv(rgb).reshape(-1, 3)
    vivid = hsv[(hsv[:, 1] >= min_saturation) & (hsv[:, 2] >= min_value)]
    names = [n for n, c in colors.items() if rgb_to_hsv(np.array(c, np.uint8))[1] >= 0.3]
    counts = dict.fromkeys(colors, 0)
    if not names or not len(vivid):
        return counts
    hues = rgb_to_hsv(np.array([colors[n] for n in names], np.uint8))[:, 0]  # (K,)
    diff = np.abs(vivid[:, :1] - hues[None, :])  # (P, K)
    diff = np.minimum(diff, 360.0 - diff)
    nearest = diff.argmin(axis=1)
    close = diff[np.arange(len(vivid)), nearest] <= max_hue_deg
    for k, n in enumerate(np.bincount(nearest[close], minlength=len(names))):
        counts[names[k]] = int(n)
    return counts


def non_background_fraction(rgb: NDArray[np.uint8], *, tol: int = 12) -> float:
    """Fraction of pixels of ``rgb`` (H, W, 3) that differ from its most common colour.

    An empty view is its background colour with a line of text ("No data available."); a view
    showing an image is mostly not.
    """
    flat = rgb.reshape(-1, 3).astype(np.int16)
    if not len(flat):
        return 0.0
    values, counts = np.unique(flat, axis=0, return_counts=True)
    background = values[counts.argmax()]
    return float((np.abs(flat - background).max(axis=1) > tol).mean())


def crop(rgb: NDArray[np.uint8], box: tuple[float, float, float, float]) -> NDArray[np.uint8]:
    """Crop (H, W, 3) to ``box`` = (x0, y0, x1, y1) given as fractions of the width and height."""
    h, w = rgb.shape[:2]
    x0, y0, x1, y1 = box
    return rgb[int(y0 * h) : int(y1 * h), int(x0 * w) : int(x1 * w)]
