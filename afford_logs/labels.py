"""Label sets: the 19 OpenAD affordance classes, OpenAD's synonyms, held-out labels, colours.

The order is OpenAD's (``none`` last); class ids everywhere in afford-logs index into
:data:`AFFORDANCES`. :data:`SYNONYMS` is OpenAD's "zero-shot" test: each word is replaced by a
synonym while the points keep their labels. :data:`HELD_OUT` is a stricter test that OpenAD
does not have: the points of these labels are ignored by the training loss, so a model never
sees them, and the test asks it to find them from the text alone.
"""

from __future__ import annotations

import re

from afford_logs.errors import LabelError

AFFORDANCES: tuple[str, ...] = (
    "grasp",
    "contain",
    "lift",
    "openable",
    "layable",
    "sittable",
    "support",
    "wrap_grasp",
    "pourable",
    "move",
    "display",
    "pushable",
    "pull",
    "listen",
    "wear",
    "press",
    "cut",
    "stab",
    "none",
)
"""The 19 classes in OpenAD's order; index = class id; ``none`` (id 18) last."""

NONE_ID: int = AFFORDANCES.index("none")

DEFAULT_QUERY: tuple[str, ...] = AFFORDANCES
"""The labels ``infer`` queries when none are given: the 18 OpenAD affordances, ``none`` last,
so every point gets one of the 19 classes ``eval-recording`` scores."""
NUM_CLASSES: int = len(AFFORDANCES)

IGNORE_INDEX: int = -100
"""Training target of points the loss ignores (held-out labels); torch's default ignore index."""

SYNONYMS: tuple[str, ...] = (
    "grab",
    "accommodate",
    "raise",
    "unlock",
    "rest",
    "take a seat",
    "bear",
    "wrap",
    "pour",
    "reposition",
    "demonstrate",
    "push",
    "drag",
    "hear",
    "clothe",
    "thumb",
    "slice",
    "jab",
    "none",
)
"""OpenAD's synonym for each class, same order as :data:`AFFORDANCES`."""

HELD_OUT: tuple[str, ...] = ("pourable", "listen", "stab")
"""Affordances never seen in training (true zero-shot split).

Chosen so that each has a seen neighbour in meaning and in geometry (pourable ~ contain,
listen ~ wear, stab ~ cut) while its own points are on parts no seen label covers: a model can
only find them by what the text encoder knows.
"""

HELD_OUT_IDS: tuple[int, ...] = tuple(AFFORDANCES.index(n) for n in HELD_OUT)
SEEN: tuple[str, ...] = tuple(n for n in AFFORDANCES if n not in HELD_OUT)

# One fixed colour per class (RGB 0-255), distinct hues; ``none`` is grey.
COLORS: dict[str, tuple[int, int, int]] = {
    "grasp": (230, 25, 75),
    "contain": (60, 180, 75),
    "lift": (255, 225, 25),
    "openable": (0, 130, 200),
    "layable": (245, 130, 48),
    "sittable": (145, 30, 180),
    "support": (70, 240, 240),
    "wrap_grasp": (240, 50, 230),
    "pourable": (210, 245, 60),
    "move": (250, 190, 212),
    "display": (0, 128, 128),
    "pushable": (220, 190, 255),
    "pull": (170, 110, 40),
    "listen": (255, 250, 200),
    "wear": (128, 0, 0),
    "press": (170, 255, 195),
    "cut": (128, 128, 0),
    "stab": (0, 0, 128),
    "none": (160, 160, 160),
}

_EXTRA_PALETTE: tuple[tuple[int, int, int], ...] = (
    (255, 99, 71),
    (46, 139, 87),
    (65, 105, 225),
    (218, 165, 32),
    (199, 21, 133),
    (32, 178, 170),
    (255, 140, 0),
    (106, 90, 205),
)


def color_of(label: str, index: int = 0) -> tuple[int, int, int]:
    """Return the fixed colour of a label; free-text labels get a palette colour by index."""
    key = label.strip().lower()
    if key in COLORS:
        return COLORS[key]
    if key in SYNONYMS:
        return COLORS[AFFORDANCES[SYNONYMS.index(key)]]
    return _EXTRA_PALETTE[index % len(_EXTRA_PALETTE)]


def describe_labels(labels: tuple[str, ...] | list[str]) -> str:
    """Name a query for people: "the 18 OpenAD affordances + none" for the default, else the list."""
    if tuple(labels) == DEFAULT_QUERY:
        return "the 18 OpenAD affordances + none (the default; --labels to choose others)"
    return ", ".join(labels)


def parse_labels(text: str | list[str] | tuple[str, ...], *, add_none: bool = True) -> list[str]:
    """Split a comma-separated free-text label list, strip blanks, drop duplicates.

    ``none`` is appended (as the last label) when missing and ``add_none`` is set, because the
    model always needs a background class. Raises :class:`LabelError` when nothing is left.
    """
    items = re.split(r"[,;\n]", text) if isinstance(text, str) else list(text)
    out: list[str] = []
    for item in items:
        label = " ".join(str(item).split())
        if label and label.lower() not in {o.lower() for o in out}:
            out.append(label)
    real = [o for o in out if o.lower() != "none"]
    if not real:
        raise LabelError(
            f"no labels given in {text!r}: pass free-text labels separated by commas, "
            'for example --labels "grasp, pour"'
        )
    if add_none:
        out = real + ["none"]
    return out
