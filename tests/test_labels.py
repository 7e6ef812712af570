from __future__ import annotations

import pytest

from afford_logs.errors import LabelError
from afford_logs.labels import (
    AFFORDANCES,
    COLORS,
    HELD_OUT,
    NONE_ID,
    SEEN,
    SYNONYMS,
    color_of,
    parse_labels,
)


def test_openad_order_and_none_last() -> None:
    assert len(AFFORDANCES) == 19
    assert AFFORDANCES[0] == "grasp" and AFFORDANCES[7] == "wrap_grasp"
    assert AFFORDANCES[-1] == "none" and NONE_ID == 18
    assert len(SYNONYMS) == 19 and SYNONYMS[5] == "take a seat" and SYNONYMS[-1] == "none"


def test_held_out_split() -> None:
    assert len(HELD_OUT) >= 3
    assert set(HELD_OUT) <= set(AFFORDANCES[:-1])
    assert set(HELD_OUT).isdisjoint(SEEN) and "none" in SEEN
    assert len(SEEN) + len(HELD_OUT) == 19


def test_colours_distinct() -> None:
    assert set(COLORS) == set(AFFORDANCES)
    assert len(set(COLORS.values())) == 19
    assert color_of("pour") == COLORS["pourable"]
    assert color_of("squeeze", 0) != color_of("squeeze", 1)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("grasp, pour", ["grasp", "pour", "none"]),
        (" grasp ;; Grasp,none, hold  it ", ["grasp", "hold it", "none"]),
        (["cut", "none", "stab"], ["cut", "stab", "none"]),
    ],
)
def test_parse_labels(text: str, expected: list[str]) -> None:
    assert parse_labels(text) == expected


@pytest.mark.parametrize("text", ["", " , ,", "none", ",,none,"])
def test_parse_labels_empty(text: str) -> None:
    with pytest.raises(LabelError, match="no labels"):
        parse_labels(text)
