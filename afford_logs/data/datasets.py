"""The OpenAD / 3D AffordanceNet pickle schema: write, read, load as arrays, generate.

Files (one folder per dataset; the names OpenAD's loader opens):

- ``full_shape_{train,val,test}_data.pkl``, ``partial_view_{train,val,test}_data.pkl``:
  a list of records ``{"shape_id": str, "semantic class": str, "affordance": [names],
  "full_shape": {"coordinate": (N, 3) float32, "label": (N,) uint8}}`` (uint8 keeps files
  small; readers take any integer or integral float dtype, shape (N,) or (N, 1)); partial-view records
  carry ``"partial": {view_id: {"coordinate", "label"}}`` instead of ``"full_shape"``.
  ``affordance`` lists the affordances that occur on the record's category (without
  ``none``); ``label`` holds class ids into :data:`afford_logs.labels.AFFORDANCES`.
- ``part_{train,val,test}_data.pkl``: the part-segmentation task for teacher pre-training;
  the same record shape with ``full_shape.label`` = global part id, and ``part_names.json``
  beside them: ``{"part_names": ["mug/body", ...]}``, the index being the id.
- ``synth_affordance.json`` / ``synth_parts.json``: what :func:`generate_dataset` made (task,
  seed, counts, label fractions); a folder can hold both tasks.

Original 3D AffordanceNet records are read too: their ``label`` is a dict of per-affordance
float scores (N,) or (N, 1). They become one class per point: the affordance with the highest
score when that score is at least 0.5, otherwise ``none`` (ties go to the earlier class in
AFFORDANCES order). Semantic classes in CamelCase (``StorageFurniture``) map to afford-logs'
snake-case names (``storage_furniture``).

Pickle runs code while loading; :func:`read_records` uses an unpickler that only rebuilds
numpy arrays and plain containers, so a dataset file cannot execute anything.
"""

from __future__ import annotations

import functools
import json
import pickle
import re
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from numpy.typing import NDArray

from afford_logs.atomic import atomic_output
from afford_logs.data.workers import map_chunks
from afford_logs.errors import ConfigError, DatasetError, OutputError
from afford_logs.labels import AFFORDANCES, NONE_ID

SPLITS: tuple[str, ...] = ("train", "val", "test")
SPLIT_FRACTIONS: tuple[float, float, float] = (0.7, 0.1, 0.2)
TASKS: tuple[str, ...] = ("full", "partial", "parts")
AFFORDANCE_TASKS: tuple[str, ...] = ("full", "partial")
"""The tasks of an affordance model (``parts`` is the teacher's)."""
FILE_PATTERNS: dict[str, str] = {
    "full": "full_shape_{split}_data.pkl",
    "partial": "partial_view_{split}_data.pkl",
    "parts": "part_{split}_data.pkl",
}
PART_NAMES_FILE = "part_names.json"
GENERATE_TASKS: tuple[str, ...] = ("affordance", "parts", "scan")
"""What ``synth dataset --task`` makes: shapes (full + partial views), part segmentation for
the teacher, or scan crops cut from rendered scenes (:mod:`afford_logs.data.scan`)."""
SIDES: tuple[str, ...] = ("front", "any")
"""Which sides partial views see of the objects that face their user (a monitor, a clock, a
laptop, a fridge: :data:`~afford_logs.data.shapes.FRONT_VIEW_CATEGORIES`). ``any`` (the
default): from every side, as a robot that moves around a room sees them (the back of a
monitor is ``none``, and a model trained on front views alone calls half of it ``display``);
``front``: within 75 degrees of their front, where their affordances are (the datasets made
before this option). Other objects are seen from every side either way, and full shapes do
not change."""


# ---------------------------------------------------------------- reading


class _ArrayUnpickler(pickle.Unpickler):
    """Rebuild numpy arrays and builtin containers only; refuse every other global."""

    _ALLOWED = {
        ("numpy", "ndarray"),
        ("numpy", "dtype"),
        ("numpy.core.multiarray", "_reconstruct"),
        ("numpy.core.multiarray", "scalar"),
        ("numpy._core.multiarray", "_reconstruct"),
        ("numpy._core.multiarray", "scalar"),
        ("numpy.core.numeric", "_frombuffer"),
        ("numpy._core.numeric", "_frombuffer"),
        ("collections", "OrderedDict"),
        ("_codecs", "encode"),  # bytes in protocol-2 pickles
    }

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in self._ALLOWED:
            if module.startswith("numpy.core"):
                module = module.replace("numpy.core", "numpy._core", 1)
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"refusing to load {module}.{name}")


def _hard_labels(scores: dict[Any, Any], n: int, where: str) -> NDArray[np.int64]:
    """Turn 3D AffordanceNet per-affordance scores into one class id per point."""
    table = np.zeros((n, NONE_ID), dtype=np.float32)
    for name, values in scores.items():
        key = str(name).strip().lower()
        if key not in AFFORDANCES or key == "none":
            raise DatasetError(f"{where}: unknown affordance {name!r} in the label scores")
        arr = np.asarray(values, dtype=np.float32).reshape(-1)
        if arr.shape[0] != n:
            raise DatasetError(
                f"{where}: scores of {name!r} have {arr.shape[0]} values for {n} points"
            )
        table[:, AFFORDANCES.index(key)] = arr
    best = table.argmax(axis=1)
    hit = table[np.arange(n), best] >= 0.5
    return np.where(hit, best, NONE_ID).astype(np.int64)


def _clean_cloud(data: Any, where: str) -> dict[str, NDArray]:
    if not isinstance(data, dict) or "coordinate" not in data or "label" not in data:
        raise DatasetError(f"{where}: expected a dict with 'coordinate' and 'label'")
    try:
        coord = np.asarray(data["coordinate"], dtype=np.float32)
    except (TypeError, ValueError) as err:
        raise DatasetError(f"{where}: 'coordinate' is not numeric ({err})") from err
    if coord.ndim != 2 or coord.shape[1] < 3:
        raise DatasetError(f"{where}: 'coordinate' must have shape (N, 3), got {coord.shape}")
    coord = np.ascontiguousarray(coord[:, :3])
    if not np.isfinite(coord).all():
        raise DatasetError(f"{where}: 'coordinate' holds NaN or infinite values")
    n = len(coord)
    if isinstance(data["label"], dict):
        label = _hard_labels(data["label"], n, where)
    else:
        raw = np.asarray(data["label"])
        if raw.size != n or (raw.ndim == 2 and raw.shape[1] != 1) or raw.ndim > 2:
            raise DatasetError(
                f"{where}: 'label' must have shape (N,) or (N, 1) with N = {n}, got {raw.shape}"
            )
        raw = raw.reshape(-1)
        if raw.dtype.kind == "f":
            if not np.all(np.isfinite(raw)) or np.any(raw != np.round(raw)):
                raise DatasetError(f"{where}: 'label' holds non-integer class ids")
        elif raw.dtype.kind not in "iub":
            raise DatasetError(f"{where}: 'label' has dtype {raw.dtype}, expected class ids")
        label = raw.astype(np.int64)
        if n and label.min() < 0:
            raise DatasetError(f"{where}: 'label' holds negative class ids")
    return {"coordinate": coord, "label": label}


def read_records(path: str | Path) -> list[dict[str, Any]]:
    """Read one OpenAD / 3D AffordanceNet pickle file into validated records.

    Returns records with the file's keys; every cloud has ``coordinate`` (N, 3) float32 and
    ``label`` (N,) int64 (hard labels, see the module docstring for AffordanceNet scores).
    Raises :class:`DatasetError` naming the file and the problem.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(
            f"{path}: no such dataset file (make one with `afford-logs synth dataset`)"
        )
    try:
        with path.open("rb") as f:
            raw = _ArrayUnpickler(f).load()
    except (
        pickle.UnpicklingError,
        EOFError,
        AttributeError,
        ImportError,
        IndexError,
        ValueError,
        TypeError,
        MemoryError,
    ) as err:
        raise DatasetError(f"{path}: not a readable OpenAD pickle file ({err})") from err
    if not isinstance(raw, list | tuple):
        raise DatasetError(f"{path}: expected a list of records, got {type(raw).__name__}")
    records: list[dict[str, Any]] = []
    for i, rec in enumerate(raw):
        where = f"{path.name} record {i}"
        if not isinstance(rec, dict):
            raise DatasetError(f"{path}: record {i} is a {type(rec).__name__}, expected a dict")
        missing = [k for k in ("shape_id", "semantic class") if k not in rec]
        if missing:
            raise DatasetError(f"{path}: record {i} lacks {', '.join(map(repr, missing))}")
        out = dict(rec)
        out["shape_id"] = str(rec["shape_id"])
        out["semantic class"] = str(rec["semantic class"])
        out["affordance"] = [str(a) for a in rec.get("affordance", [])]
        if "full_shape" in rec:
            out["full_shape"] = _clean_cloud(rec["full_shape"], f"{where} full_shape")
        if "partial" in rec:
            if not isinstance(rec["partial"], dict) or not rec["partial"]:
                raise DatasetError(
                    f"{path}: record {i} 'partial' must be a non-empty dict of views"
                )
            out["partial"] = {
                view: _clean_cloud(data, f"{where} view {view!r}")
                for view, data in rec["partial"].items()
            }
        if "full_shape" not in out and "partial" not in out:
            raise DatasetError(f"{path}: record {i} has neither 'full_shape' nor 'partial'")
        records.append(out)
    return records


# ---------------------------------------------------------------- writing


def write_split(path: str | Path, records: Sequence[dict[str, Any]]) -> None:
    """Write records to an OpenAD pickle file atomically (temporary name, then rename)."""
    path = Path(path)
    if not path.parent.is_dir():
        raise OutputError(f"{path}: folder {path.parent} does not exist")
    for i, rec in enumerate(records):
        if "shape_id" not in rec or "semantic class" not in rec:
            raise DatasetError(f"{path}: record {i} lacks 'shape_id' or 'semantic class'")
        if "full_shape" not in rec and "partial" not in rec:
            raise DatasetError(f"{path}: record {i} has neither 'full_shape' nor 'partial'")
    with atomic_output(path, force=True) as tmp, tmp.open("wb") as f:
        pickle.dump(list(records), f, protocol=4)


@dataclass(frozen=True)
class LazyDict:
    """A dict value for :func:`stream_records`: its ``(key, value)`` items, produced as written."""

    items: Iterable[tuple[Any, Any]]


def stream_records(stream: BinaryIO, records: Iterable[Iterable[tuple[str, Any]]]) -> None:
    """Write an OpenAD pickle (a list of record dicts) one item at a time, in bounded memory.

    Each record is its ``(key, value)`` items; a :class:`LazyDict` value (a record's views) is
    written item by item too. The file loads like one of :func:`write_split`: plain lists,
    dicts and numpy arrays. The containers' opcodes are written here and each value is
    pickled on its own (protocol 3: no frames to stitch, no memo shared between values), so
    only one view is in memory at a time, however long the recording was.
    """

    def value(obj: Any) -> None:
        if isinstance(obj, LazyDict):
            stream.write(pickle.EMPTY_DICT)
            for key, item in obj.items:
                value(key)
                value(item)
                stream.write(pickle.SETITEM)
        else:
            stream.write(pickle.dumps(obj, protocol=3)[2:-1])  # without PROTO and STOP

    stream.write(pickle.PROTO + b"\x03" + pickle.EMPTY_LIST)
    for record in records:
        value(LazyDict(record))
        stream.write(pickle.APPEND)
    stream.write(pickle.STOP)


# ---------------------------------------------------------------- arrays


@dataclass(frozen=True, eq=False)
class SplitArrays:
    """One split as stacked arrays, ready for a model.

    ``points`` (M, N, 3) float32 normalised to the unit sphere; ``labels`` (M, N) int64;
    ``categories`` and ``shape_ids`` (M,); ``class_names`` the names of the label ids
    (AFFORDANCES for the affordance tasks, the global part names for ``parts``).
    """

    points: NDArray[np.float32]
    labels: NDArray[np.int64]
    categories: tuple[str, ...]
    shape_ids: tuple[str, ...]
    class_names: tuple[str, ...]


def canonical_category(name: str) -> str:
    """Map a 3D AffordanceNet class name (``TrashCan``) to afford-logs' name (``trash_can``)."""
    snake = re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", name.strip())
    return re.sub(r"[\s\-]+", "_", snake).lower()


def read_part_names(data_dir: str | Path) -> tuple[str, ...]:
    """Read ``part_names.json`` of a parts dataset."""
    path = Path(data_dir) / PART_NAMES_FILE
    try:
        names = json.loads(path.read_text())["part_names"]
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing; a parts dataset needs its part name list") from None
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        raise DatasetError(f'{path}: expected {{"part_names": [...]}} ({err})') from err
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise DatasetError(f"{path}: 'part_names' must be a list of strings")
    return tuple(names)


def load_split(data_dir: str | Path, *, split: str, task: str = "full") -> SplitArrays:
    """Load one split of a dataset folder as arrays (partial: one row per view).

    Every cloud is re-normalised to the unit sphere (OpenAD's loader does the same), so
    files with raw coordinates load like ours. All clouds must have the same point count.
    """
    if split not in SPLITS:
        raise ConfigError(f"unknown split {split!r}: use one of {', '.join(SPLITS)}")
    if task not in TASKS:
        raise ConfigError(f"unknown task {task!r}: use one of {', '.join(TASKS)}")
    data_dir = Path(data_dir)
    path = data_dir / FILE_PATTERNS[task].format(split=split)
    class_names = read_part_names(data_dir) if task == "parts" else AFFORDANCES
    records = read_records(path)
    clouds: list[dict[str, NDArray]] = []
    categories: list[str] = []
    shape_ids: list[str] = []
    for i, rec in enumerate(records):
        if task == "partial":
            if "partial" not in rec:
                raise DatasetError(f"{path}: record {i} has no 'partial' views")
            views = list(rec["partial"].values())
        else:
            if "full_shape" not in rec:
                raise DatasetError(f"{path}: record {i} has no 'full_shape'")
            views = [rec["full_shape"]]
        clouds += views
        categories += [canonical_category(rec["semantic class"])] * len(views)
        shape_ids += [rec["shape_id"]] * len(views)
    if not clouds:
        return SplitArrays(
            points=np.zeros((0, 0, 3), np.float32),
            labels=np.zeros((0, 0), np.int64),
            categories=(),
            shape_ids=(),
            class_names=tuple(class_names),
        )
    sizes = {len(c["coordinate"]) for c in clouds}
    if len(sizes) != 1:
        raise DatasetError(
            f"{path}: clouds have different point counts {sorted(sizes)}; resample them to one N"
        )
    points = np.stack([c["coordinate"] for c in clouds]).astype(np.float64)  # (M, N, 3)
    labels = np.stack([c["label"] for c in clouds])  # (M, N)
    if labels.size and labels.max() >= len(class_names):
        raise DatasetError(
            f"{path}: label id {int(labels.max())} is out of range for {len(class_names)} classes"
        )
    points -= points.mean(axis=1, keepdims=True)
    radius = np.sqrt((points**2).sum(axis=2)).max(axis=1)  # (M,)
    points /= np.where(radius > 0, radius, 1.0)[:, None, None]
    return SplitArrays(
        points=points.astype(np.float32),
        labels=labels.astype(np.int64),
        categories=tuple(categories),
        shape_ids=tuple(shape_ids),
        class_names=tuple(class_names),
    )


def class_weights(labels: NDArray[np.int64], *, num_classes: int) -> NDArray[np.float32]:
    """OpenAD's class weights ``w_c = (max_k n_k / n_c) ** (1/3)`` from label counts.

    ``labels`` of any shape. A class that never occurs (n_c = 0) gets weight 0: it cannot
    contribute to the loss, and an infinite weight would only break arithmetic. Raises ValueError on ids outside [0, num_classes).
    """
    flat = np.asarray(labels).reshape(-1)
    if flat.size and (flat.min() < 0 or flat.max() >= num_classes):
        raise ValueError(f"labels must lie in [0, {num_classes}), got {flat.min()}..{flat.max()}")
    counts = np.bincount(flat, minlength=num_classes).astype(np.float64)
    weights = np.zeros(num_classes, dtype=np.float64)
    present = counts > 0
    if present.any():
        weights[present] = (counts.max() / counts[present]) ** (1.0 / 3.0)
    return weights.astype(np.float32)


# ---------------------------------------------------------------- generating


def assign_splits(categories: Sequence[str], *, seed: int) -> list[str]:
    """Split shapes 70/10/20, stratified by category, deterministic by seed.

    Within each category the shapes are ranked by a seeded permutation; all shapes are then
    ordered by relative rank, and cut by position, so every split gets every category in
    proportion. With at least 3 shapes, val and test hold at least one each.
    """
    n = len(categories)
    rank = np.zeros(n)
    cats = np.asarray(categories)
    for k, cat in enumerate(sorted(set(categories))):
        idx = np.flatnonzero(cats == cat)
        perm = np.random.default_rng([seed, 0x5011, k]).permutation(len(idx))
        rank[idx[perm]] = (np.arange(len(idx)) + 0.5) / len(idx)
    tie = np.random.default_rng([seed, 0x5012]).random(n)
    order = np.lexsort((tie, rank))
    n_train = round(SPLIT_FRACTIONS[0] * n)
    n_val = round(SPLIT_FRACTIONS[1] * n)
    if n >= 3:
        n_val = max(1, n_val)
        n_train = min(n_train, n - n_val - 1)
    out = ["test"] * n
    for pos, i in enumerate(order):
        out[i] = "train" if pos < n_train else "val" if pos < n_train + n_val else "test"
    return out


def _fractions(counts: NDArray[np.int64], names: Sequence[str]) -> dict[str, float]:
    total = max(int(counts.sum()), 1)
    return {name: float(c) / total for name, c in zip(names, counts, strict=True)}


def dataset_files(task: str) -> list[str]:
    """Return the file names :func:`generate_dataset` writes for ``task``."""
    if task not in GENERATE_TASKS:
        raise ConfigError(f"unknown task {task!r}: use one of {', '.join(GENERATE_TASKS)}")
    keys = {"affordance": ("full", "partial"), "parts": ("parts",), "scan": ("partial",)}[task]
    names = [FILE_PATTERNS[k].format(split=s) for s in SPLITS for k in keys]
    return names + ([PART_NAMES_FILE] if task == "parts" else []) + [summary_file(task)]


def summary_file(task: str) -> str:
    """Name of the JSON summary :func:`generate_dataset` writes (one per task, so both fit)."""
    return f"synth_{task}.json"


def make_record(
    index: int,
    *,
    seed: int,
    task: str,
    points: int = 2048,
    views: int = 4,
    sides: str = "any",
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Generate shape ``index`` of a dataset: its full-shape (or parts) and partial record.

    The shape's category is ``index mod C`` over the task's category pool and its generator
    is seeded with (seed, index), so the record does not depend on any other shape. Partial
    views are what a D435 on a robot sees (:func:`afford_logs.data.views.sensor_partial`;
    ``sides``: see :data:`SIDES`). Returns (full record, partial record or None for the parts
    task).
    """
    from afford_logs.data.shapes import (
        CATEGORIES,
        PART_OFFSET,
        SOURCE_CATEGORIES,
        category_affordances,
        make_shape,
        sample_full,
    )
    from afford_logs.data.views import sensor_partial

    pool = CATEGORIES if task == "affordance" else SOURCE_CATEGORIES
    cat = pool[index % len(pool)]
    rng = np.random.default_rng([seed, index])
    shape = make_shape(cat, rng)
    base = {
        "shape_id": f"{cat}_{seed}_{index:06d}",
        "semantic class": cat,
        "affordance": category_affordances(cat),
    }
    sample = sample_full(shape, n=points, rng=rng)
    label = sample["part"] + PART_OFFSET[cat] if task == "parts" else sample["label"]
    full = base | {
        "full_shape": {"coordinate": sample["coordinate"], "label": label.astype(np.uint8)}
    }
    if task == "parts":
        return full, None
    view_data = {}
    for v in range(views):
        # a D435 on a robot, with its noise
        pv = sensor_partial(shape, n=points, rng=rng, any_side=sides == "any")
        view_data[v] = {"coordinate": pv["coordinate"], "label": pv["label"].astype(np.uint8)}
    return full, base | {"partial": view_data}


def _make_chunk(
    indices: Sequence[int], seed: int, task: str, points: int, views: int, sides: str
) -> list[tuple[dict[str, Any], dict[str, Any] | None]]:
    return [
        make_record(i, seed=seed, task=task, points=points, views=views, sides=sides)
        for i in indices
    ]


def generate_dataset(
    out_dir: str | Path,
    *,
    shapes: int,
    seed: int,
    task: str = "affordance",
    points: int = 2048,
    views: int = 4,
    workers: int = 1,
    progress: bool = True,
    sides: str = "any",
) -> dict[str, Any]:
    """Generate a synthetic dataset of procedural shapes into ``out_dir``.

    ``task="affordance"`` writes the full-shape and partial-view files (``views`` per shape) of
    :data:`afford_logs.data.shapes.CATEGORIES`; ``task="parts"`` writes the part-segmentation
    files over the larger source set :data:`afford_logs.data.shapes.SOURCE_CATEGORIES` plus
    ``part_names.json``. Shapes come from :func:`make_record`, so the result is the same for
    any number of ``workers`` (processes). Returns a JSON-able summary (also written to
    ``synth_{task}.json``): counts per split and category, and the fraction of points per label.
    """
    from afford_logs.data.shapes import CATEGORIES, PART_NAMES, SOURCE_CATEGORIES

    if task not in GENERATE_TASKS:
        raise ConfigError(f"unknown task {task!r}: use one of {', '.join(GENERATE_TASKS)}")
    if task == "scan":
        raise ConfigError(
            "scan crops come from rendered scenes, not shapes: use "
            "afford_logs.data.scan.generate_scan_dataset (synth dataset --task scan --scenes N)"
        )
    if sides not in SIDES:
        raise ConfigError(f"unknown sides {sides!r}: use one of {', '.join(SIDES)}")
    if shapes < 1 or points < 16 or views < 1 or workers < 1:
        raise ConfigError(
            "need shapes >= 1, points >= 16, views >= 1 and workers >= 1 "
            f"(got {shapes}, {points}, {views}, {workers})"
        )
    if len(PART_NAMES) > 255:
        raise DatasetError(f"{len(PART_NAMES)} part names do not fit the uint8 label field")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    pool = CATEGORIES if task == "affordance" else SOURCE_CATEGORIES
    cats = [pool[i % len(pool)] for i in range(shapes)]
    splits = assign_splits(cats, seed=seed)
    names = AFFORDANCES if task == "affordance" else PART_NAMES
    full: dict[str, list[dict[str, Any]]] = {s: [] for s in SPLITS}
    partial: dict[str, list[dict[str, Any]]] = {s: [] for s in SPLITS}
    counts_full = np.zeros(len(names), np.int64)
    counts_partial = np.zeros(len(names), np.int64)
    make = functools.partial(
        _make_chunk, seed=seed, task=task, points=points, views=views, sides=sides
    )
    made = map_chunks(
        make,
        shapes,
        chunk=16,
        workers=workers,
        desc=f"synth {task}",
        unit="shape",
        progress=progress,
    )
    for i, (rec, prec) in made:
        full[splits[i]].append(rec)
        counts_full += np.bincount(rec["full_shape"]["label"], minlength=len(names))
        if prec is not None:
            partial[splits[i]].append(prec)
            for view in prec["partial"].values():
                counts_partial += np.bincount(view["label"], minlength=len(names))
    files: dict[str, int] = {}
    for split in SPLITS:
        outputs = (
            [("full", full), ("partial", partial)] if task == "affordance" else [("parts", full)]
        )
        for key, recs in outputs:
            name = FILE_PATTERNS[key].format(split=split)
            write_split(out / name, recs[split])
            files[name] = len(recs[split])
    if task == "parts":
        _write_json(out / PART_NAMES_FILE, {"part_names": list(PART_NAMES)})
    summary: dict[str, Any] = {
        "out_dir": str(out),
        "task": task,
        "shapes": shapes,
        "seed": seed,
        "points": points,
        "views": views if task == "affordance" else 0,
        "sides": sides if task == "affordance" else None,
        "splits": {s: splits.count(s) for s in SPLITS},
        "categories": {c: cats.count(c) for c in pool if c in cats},
        "files": files,
        "label_names": list(names),
        "label_fractions": _fractions(counts_full, names),
        "seconds": round(time.perf_counter() - t0, 2),
    }
    if task == "affordance":
        summary["partial_label_fractions"] = _fractions(counts_partial, names)
    _write_json(out / summary_file(task), summary)
    return summary


def _write_json(path: Path, obj: dict[str, Any]) -> None:
    with atomic_output(path, force=True) as tmp:
        tmp.write_text(json.dumps(obj, indent=2) + "\n")
