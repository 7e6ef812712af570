"""What a training run reads: the splits of one or more datasets, as targets and class weights.

The teacher learns the part classes of a ``parts`` dataset; the affordance models the 16 seen
affordances (:data:`afford_logs.labels.SEEN`), with the points of the held-out labels given
:data:`~afford_logs.labels.IGNORE_INDEX` so the loss never sees them, and the class weights
counted on the points the loss does see. Several datasets (full shapes, partial views, scan
crops) are trained together by listing them; each keeps its own caches.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from afford_logs.errors import ConfigError, DatasetError
from afford_logs.labels import AFFORDANCES, HELD_OUT_IDS, IGNORE_INDEX, SEEN

DATA_TASKS: tuple[str, ...] = ("full", "partial")


def data_sources(data: str | Path | Sequence[str | Path], task: str) -> list[tuple[Path, str]]:
    """Parse ``DIR`` / ``DIR:TASK`` entries (several datasets trained together) into pairs."""
    items = [data] if isinstance(data, (str, Path)) else list(data)
    if not items:
        raise ConfigError("no --data given: pass a dataset folder (afford-logs synth dataset)")
    out = []
    for item in items:
        text = str(item)
        head, sep, tail = text.rpartition(":")
        if sep and tail in DATA_TASKS and head:
            out.append((Path(head), tail))
        else:
            out.append((Path(text), task))
    return out


def seen_targets(labels: NDArray[np.int64]) -> NDArray[np.int64]:
    """Map class ids (19) to indices into SEEN (16); held-out points -> IGNORE_INDEX."""
    lut = np.full(len(AFFORDANCES), IGNORE_INDEX, dtype=np.int64)
    for i, name in enumerate(SEEN):
        lut[AFFORDANCES.index(name)] = i
    return lut[labels]


@dataclass(frozen=True, eq=False)
class TrainingSources:
    """Per split (``train``, ``val``): one ``(folder, points (M, N, 3), targets (M, N))`` per
    dataset; ``labels`` the names of the target ids; ``weight`` (L,) the class weights."""

    splits: dict[str, list[tuple[Path, NDArray[np.float32], NDArray[np.int64]]]]
    labels: tuple[str, ...]
    weight: NDArray[np.float32]


def load_training_sources(sources: list[tuple[Path, str]], *, teacher: bool) -> TrainingSources:
    """Load the train and val splits of every ``(folder, task)``; see the module docstring."""
    from afford_logs.data.datasets import class_weights, load_split

    splits: dict[str, list[tuple[Path, NDArray[np.float32], NDArray[np.int64]]]] = {}
    train_labels = []
    names: tuple[str, ...] = SEEN
    for split in ("train", "val"):
        splits[split] = []
        for folder, task in sources:
            arrays = load_split(folder, split=split, task="parts" if teacher else task)
            if teacher:
                names, targets = tuple(arrays.class_names), arrays.labels
            elif tuple(arrays.class_names) != AFFORDANCES:
                raise DatasetError(
                    f"{folder}: the {task} split's classes are not the 19 OpenAD affordances "
                    f"({', '.join(arrays.class_names[:3])}, ...); use an affordance dataset"
                )
            else:
                targets = seen_targets(arrays.labels)
            if split == "train":
                train_labels.append(arrays.labels.reshape(-1))
            splits[split].append((folder, arrays.points, targets))
    n_train = sum(len(p) for _, p, _ in splits["train"])
    if n_train < 2:
        raise DatasetError(
            f"{sources[0][0]}: the train split has {n_train} shapes; need at least 2"
        )
    labels = np.concatenate(train_labels)
    if teacher:
        weight = class_weights(labels, num_classes=len(names))
    else:
        kept = labels[~np.isin(labels, HELD_OUT_IDS)]
        weight = class_weights(kept, num_classes=len(AFFORDANCES))[
            [AFFORDANCES.index(n) for n in SEEN]
        ]
    return TrainingSources(splits=splits, labels=names, weight=weight.astype(np.float32))
