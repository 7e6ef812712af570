"""Seeded, bounded fuzzing of every reader (``tests/fuzzing.py``; long runs: benchmarks/fuzz.py).

Each of the six input kinds is damaged 40 ways (cut short, bytes flipped, a length or count
overwritten, a block zeroed, the header or the tail hit) and read to the last message by
``open_recording`` and, for an MCAP, by ``mcap_in``: every case ends in a result or one
clean AffordLogsError, within a deadline, and the damaged file is left as it was.
"""

from __future__ import annotations

import random
from collections import Counter
from pathlib import Path

import fuzzing
import pytest

CASES_PER_KIND = 40  # x 6 kinds: 240 cases
CASE_DEADLINE_S = 30


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return fuzzing.build_inputs(tmp_path_factory.mktemp("fuzz"), width=64, height=48)


def test_every_reader_survives_damaged_inputs(inputs: dict[str, Path], tmp_path: Path) -> None:
    rng = random.Random(16)
    counts: Counter[str] = Counter()
    failures = []
    for kind in fuzzing.KINDS:
        for case in range(CASES_PER_KIND):
            how = fuzzing.MUTATIONS[case % len(fuzzing.MUTATIONS)]
            path, what = fuzzing.write_case(inputs, tmp_path / kind, rng, kind=kind, how=how)
            before = fuzzing.digest(path)
            with fuzzing.deadline(CASE_DEADLINE_S, what):
                outcome = fuzzing.run_reader(fuzzing.read_everything, path)
            if fuzzing.digest(path) != before:
                outcome = fuzzing.Outcome("changed", "the reader modified its input")
            counts[outcome.status] += 1
            if outcome.failed:
                failures.append(f"{what}: {outcome.status}: {outcome.detail}")
    assert not failures, "\n".join(failures)
    assert sum(counts.values()) == len(fuzzing.KINDS) * CASES_PER_KIND
    # the mutations reach the readers: most cases end in a clean error, not a pass
    assert counts["clean"] > counts["ok"], counts


def test_a_command_on_a_damaged_input_leaves_nothing(
    inputs: dict[str, Path], tmp_path: Path
) -> None:
    """One cut recording through each writing command: one error line, no output, no temp."""
    rng = random.Random(17)
    for command in ("convert", "export", "view"):
        kind = "convert-mcap" if command == "view" else "realsense-ros1"
        src, what = fuzzing.write_case(
            inputs, tmp_path / command / "in", rng, kind=kind, how="truncate"
        )
        outcome = fuzzing.run_command(command, src, tmp_path / command / "out")
        assert not outcome.failed, f"{command} {what}: {outcome.status}: {outcome.detail}"
