"""``afford-logs view OUT.mcap --serve`` opened in a real headless Chromium.

What a person debugging a remote run sees: the web viewer served by ``view --serve``, loaded in
a browser, draws the object points in the label colours of the annotation context and shows the
colour and depth images. The recording is rendered here (``synth recording``), ``infer`` runs the
shipped model on it, ``view --serve`` runs as the installed command in its own process.

Skips, with the reason, when playwright or Chromium is missing; ``make e2e`` installs both.
Set ``AFFORD_LOGS_E2E_SCREENSHOT=docs/rerun-web.png`` to keep the screenshot (that is how the
picture in docs/rerun.md is made).
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from e2e_browser import (
    browser_page,
    count_label_pixels,
    crop,
    find_chromium,
    free_port,
    non_background_fraction,
    poll_screenshots,
)

from afford_logs.labels import color_of

CHROMIUM, WHY_NOT = find_chromium()
# make e2e sets AFFORD_LOGS_E2E=1: there a missing browser fails instead of skipping
REQUIRED = os.environ.get("AFFORD_LOGS_E2E") == "1"
pytestmark = pytest.mark.skipif(CHROMIUM is None and not REQUIRED, reason=WHY_NOT)

LABELS = ("grasp", "contain", "pourable")
VIEWPORT = (1600, 900)
# Regions of the default blueprint (viz/log.py make_blueprint: 3D tabs and a side column at
# 3:2, the side rows colour : depth : timings at 2 : 2 : 1) as fractions of the viewport, inside
# the viewer's top bar and bottom time panel.
REGION_3D = (0.0, 0.07, 0.6, 0.93)
REGION_COLOR = (0.61, 0.07, 0.99, 0.40)
REGION_DEPTH = (0.61, 0.44, 0.99, 0.77)
MIN_LABEL_PIXELS = 150  # a label on >= 5 % of the shown frame's object points covers far more
MIN_IMAGE_FRACTION = 0.5  # an image view that shows its image is mostly not its background
LOAD_TIMEOUT_S = 150.0


@pytest.fixture(scope="module")
def infer_output(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, float]]:
    """A 2-frame synthetic recording through ``infer`` (shipped model); returns the MCAP and the
    share of each label among the last frame's object points (the frame the viewer shows)."""
    from afford_logs.data.scenes import synth_recording
    from afford_logs.infer import infer_recording
    from afford_logs.types import FramePrediction

    d = tmp_path_factory.mktemp("e2e")
    bag = d / "scene.bag"
    synth_recording(bag, layout="realsense-ros1", frames=2, objects=3, seed=1, progress=False)
    results: list[FramePrediction] = []
    out = d / "scene-afford.mcap"
    infer_recording(
        src=bag, dst=out, labels=", ".join(LABELS), progress=False, on_frame=results.append
    )
    last = results[-1]
    counts = np.bincount(last.affordance_ids, minlength=len(last.labels))
    total = max(1, int(counts.sum()))
    shares = {label: float(c) / total for label, c in zip(last.labels, counts, strict=True)}
    return out, shares


def _afford_logs() -> list[str]:
    """The installed ``afford-logs`` command of this environment."""
    script = Path(sys.executable).with_name("afford-logs")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "afford_logs.cli.main"]


def _serve(mcap: Path, web: int, grpc: int, log: Path) -> tuple[subprocess.Popen[str], str]:
    """Start ``afford-logs view MCAP --serve`` and return it with the address it prints.

    Its stderr (progress) goes to ``log``: a pipe nobody reads could fill and stall it.
    """
    with log.open("w") as err_file:
        proc = subprocess.Popen(
            [*_afford_logs(), "view", str(mcap), "--serve", "--web-port", str(web)]
            + ["--grpc-port", str(grpc)],
            stdout=subprocess.PIPE,
            stderr=err_file,
            text=True,
            env={**os.environ, "RERUN_ANALYTICS": "0"},
        )
    assert proc.stdout is not None
    line = proc.stdout.readline()  # blocks until the server listens (or view fails)
    found = re.search(r"(http://127\.0\.0\.1:\d+/\S*)", line)
    if found is None:
        proc.kill()
        proc.wait(timeout=10)
        pytest.fail(f"view --serve printed no address: {line!r} {log.read_text()[-2000:]}")
    return proc, found.group(1)


def _stop(proc: subprocess.Popen[str]) -> int:
    """Ctrl-C the server the way a user does; return its exit code."""
    proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=10)
        raise


def test_web_viewer_draws_labels_and_images(
    infer_output: tuple[Path, dict[str, float]], tmp_path: Path
) -> None:
    assert CHROMIUM is not None, WHY_NOT
    mcap, shares = infer_output
    colors = {label: color_of(label, k) for k, label in enumerate(LABELS)}
    shown = [label for label in LABELS if shares.get(label, 0.0) >= 0.05]
    assert shown, f"the model put no label on 5 % of the object points: {shares}"

    def drawn(image: np.ndarray) -> bool:
        counts = count_label_pixels(crop(image, REGION_3D), colors)
        return (
            all(counts[label] >= MIN_LABEL_PIXELS for label in shown)
            and non_background_fraction(crop(image, REGION_COLOR)) >= MIN_IMAGE_FRACTION
            and non_background_fraction(crop(image, REGION_DEPTH)) >= MIN_IMAGE_FRACTION
        )

    web, grpc = free_port(), free_port()
    proc, url = _serve(mcap, web, grpc, tmp_path / "view.log")
    shot = tmp_path / "rerun-web.png"
    try:
        with browser_page(CHROMIUM, width=VIEWPORT[0], height=VIEWPORT[1]) as page:
            page.goto(url, wait_until="load", timeout=60_000)
            image, ok, waited = poll_screenshots(page, shot, done=drawn, timeout_s=LOAD_TIMEOUT_S)
            banner = page.evaluate("document.title")
    finally:
        code = _stop(proc)
    keep = os.environ.get("AFFORD_LOGS_E2E_SCREENSHOT")
    if keep:
        shutil.copyfile(shot, keep)

    counts = count_label_pixels(crop(image, REGION_3D), colors)
    color_fraction = non_background_fraction(crop(image, REGION_COLOR))
    depth_fraction = non_background_fraction(crop(image, REGION_DEPTH))
    detail = (
        f"after {waited:.0f} s (page {banner!r}): label pixels {counts} for shares {shares}, "
        f"colour view {color_fraction:.2f}, depth view {depth_fraction:.2f}; screenshot {shot}"
    )
    assert ok, "the web viewer did not draw the data " + detail
    for label in shown:
        assert counts[label] >= MIN_LABEL_PIXELS, detail
    # what dominates the object points dominates the picture
    top = max(shown, key=lambda label: shares[label])
    others = [shares[label] for label in shown if label != top]
    if not others or shares[top] >= 1.5 * max(others):
        assert counts[top] == max(counts[label] for label in shown), detail
    assert color_fraction >= MIN_IMAGE_FRACTION and depth_fraction >= MIN_IMAGE_FRACTION, detail
    # Ctrl-C stopped view and the rerun server it started: the ports are free again
    assert code == 0, f"view --serve exited {code} on Ctrl-C"
    import socket

    for port in (web, grpc):
        with socket.socket() as s:
            assert s.connect_ex(("127.0.0.1", port)) != 0, f"port {port} still open after Ctrl-C"
