"""keep_freed_memory: arrays allocated and freed frame after frame stop faulting their pages in."""

from __future__ import annotations

import subprocess
import sys

import pytest

_LOOP = """
import resource, sys
import numpy as np
from afford_logs.heap import keep_freed_memory
applied = keep_freed_memory() if sys.argv[1] == "keep" else None
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(40):  # a frame's worth of arrays: a 3.7 MB cloud and eight 1.2 MB columns
    cloud = np.ones((307_200, 3), np.float32)
    columns = [np.ones(307_200, np.float32) for _ in range(8)]
    del cloud, columns
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before, applied)
"""


def _faults(mode: str) -> tuple[int, str]:
    out = subprocess.run(
        [sys.executable, "-c", _LOOP, mode], capture_output=True, text=True, check=True
    ).stdout.split()
    return int(out[0]), out[1]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_kept_memory_is_not_faulted_in_again_frame_after_frame() -> None:
    plain, _ = _faults("plain")
    kept, applied = _faults("keep")
    if applied == "False":
        pytest.skip("the C library here is not glibc")
    # glibc gives the freed top of its heap back once it exceeds twice its (risen) mmap
    # threshold: 40 frames of 13.5 MB faulted 74,000 pages in here; kept, 3,300 (one frame)
    assert plain > 30_000
    assert kept < plain / 10


def test_it_is_set_once() -> None:
    from afford_logs.heap import keep_freed_memory

    assert keep_freed_memory() is keep_freed_memory()
