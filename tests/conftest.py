"""Shared fixtures: small, generated, fast."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

REPO = Path(__file__).resolve().parents[1]
REAL_DIR = REPO.parent / "shared" / "data" / "realsense"
REAL_BAG = REAL_DIR / "sdk_v3_d435_depth_color_640x480.bag"


@pytest.fixture(scope="session")
def real_bag() -> Path:
    """The real RealSense SDK v3 recording; tests using it skip when it is absent."""
    if not REAL_BAG.is_file():
        pytest.skip(f"real recording not present ({REAL_BAG.name} under ../shared/data/realsense)")
    return REAL_BAG
