"""Scan-domain training data: object crops cut from rendered tabletop scenes the way infer cuts them.

``afford-logs synth dataset DIR --task scan`` renders tabletop scenes with the renderer and D435
noise of ``synth recording`` (:mod:`afford_logs.data.scenes`), looks at each from several
cameras placed as a robot's would be (:data:`ELEVATION_DEG` 20-70 degrees above the table,
:data:`DISTANCE_M` 0.4-1.5 m from a point on one of the objects, any azimuth, a few degrees of
roll), and crops every view with the real localizer and cropper
(:class:`afford_logs.geometry.crops.FrameCropper`, infer's code path): so fragments of a
cluster, a rim of table left at an object's base and occlusions by a neighbour look exactly as
infer feeds them to the model, in the object frame, 2048 points. Each point's class comes from
the view's ground-truth images (table, floor and walls are ``none``).

A crop becomes a partial-view record of the OpenAD schema
(``partial_view_{split}_data.pkl``): ``shape_id`` ``scan_<scene seed>_o<object>_v<view>``,
``semantic class`` the category of the ground-truth object most of its points belong to. A crop
that is mostly background (a piece of table edge) is counted and left out. Scene ``i`` of
``--seed S`` is rendered from scene seed ``SCENE_SEED_BASE * (S + 1) + i``, far from the small
seeds ``synth recording`` is given, and splits go by scene (70/10/20): no scene is in two.
"""

from __future__ import annotations

import functools
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.data.workers import map_chunks
from afford_logs.errors import ConfigError, OutputError
from afford_logs.labels import AFFORDANCES

SCENE_SEED_BASE = 1_000_000
ELEVATION_DEG: tuple[float, float] = (20.0, 70.0)
DISTANCE_M: tuple[float, float] = (0.4, 1.5)
ROLL_DEG = 3.0
OBJECTS: tuple[int, int] = (2, 5)
"""Objects per scene, drawn uniformly (inclusive)."""
MIN_OBJECT_SHARE = 0.5
"""A crop is a record when at least this share of its points are one object's."""
CLEARANCE_M = 0.25
"""A camera no nearer than this to any surface (as ``synth recording``'s)."""


@dataclass(frozen=True)
class ScanConfig:
    """What :func:`generate_scan_dataset` makes; the same config gives the same records."""

    scenes: int
    seed: int = 0
    views: int = 4
    points: int = 2048
    width: int = 640
    height: int = 480


def scene_seed(seed: int, index: int) -> int:
    """Scene seed of scene ``index`` of a scan dataset of ``seed`` (see the module docstring)."""
    return SCENE_SEED_BASE * (seed + 1) + index


def robot_views(scene: Any, rng: np.random.Generator, views: int) -> NDArray[np.float64]:
    """Return ``views`` camera poses (V, 4, 4) T_world_depth around the objects of ``scene``.

    Each looks at a point on a random object (its footprint centre, a random height on it)
    from a random azimuth, elevation and distance (module constants); a pose nearer than
    :data:`CLEARANCE_M` to any surface is drawn again.
    """
    from afford_logs.data.camera_path import look_at

    poses = []
    while len(poses) < views:
        for _ in range(50):
            obj = scene.objects[rng.integers(len(scene.objects))]
            height = float(obj.shape.extent[2])
            target = obj.T_world_object[:3, 3] + [0.0, 0.0, rng.uniform(0.2, 0.6) * height]
            az = rng.uniform(0, 2 * np.pi)
            el = np.radians(rng.uniform(*ELEVATION_DEG))
            eye = target + rng.uniform(*DISTANCE_M) * np.array(
                [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]
            )
            if float(scene.surface_distance(eye[None].astype(np.float32))[0]) >= CLEARANCE_M:
                break
        poses.append(look_at(eye, target, np.radians(rng.uniform(-ROLL_DEG, ROLL_DEG))))
    return np.stack(poses)


def _scene_that_fits(cfg: ScanConfig, seed: int, objects: int) -> Any:
    """Build scene ``seed`` with ``objects`` objects, or as many fewer as its table holds."""
    from afford_logs.data.scenes import SceneConfig, build_scene
    from afford_logs.errors import ConfigError

    for count in range(objects, 0, -1):
        scene_cfg = SceneConfig(
            frames=cfg.views, objects=count, seed=seed, width=cfg.width, height=cfg.height
        )
        try:
            return build_scene(scene_cfg)
        except ConfigError:
            if count == 1:
                raise
    raise AssertionError("unreachable")


def scan_scene(cfg: ScanConfig, index: int) -> tuple[list[dict[str, Any]], dict[str, int]]:
    """Render scene ``index`` of ``cfg`` from its views and crop them: (records, counts).

    ``counts``: ``views``, ``crops`` (all the cropper found), ``records``, ``background``
    (crops left out, mostly table or wall), and per up source (``up_support_plane``, ...) the
    records whose object frame came from it.
    """
    from afford_logs.data.shapes import category_affordances
    from afford_logs.geometry.crops import FrameCropper, sample_labels

    seed = scene_seed(cfg.seed, index)
    rng = np.random.default_rng([seed, 0x5CA7])
    scene = _scene_that_fits(cfg, seed, int(rng.integers(OBJECTS[0], OBJECTS[1] + 1)))
    scene.set_poses(robot_views(scene, rng, cfg.views))
    records: list[dict[str, Any]] = []
    counts = {"views": cfg.views, "crops": 0, "records": 0, "background": 0}
    for view in range(cfg.views):
        frame = scene.render(view, color=False).frame
        assert frame.ground_truth is not None
        # views are not a sequence (no tracking); the samples are all a record keeps
        cropper = FrameCropper(num_points=cfg.points, map_back=False)
        _, pixel_index, crops = cropper.crops(frame)
        gt_objects = frame.ground_truth.object_ids.reshape(-1)
        for crop in crops:
            counts["crops"] += 1
            owner = np.bincount(gt_objects[pixel_index[crop.rows]].astype(np.int64))
            k = int(owner[1:].argmax()) + 1 if len(owner) > 1 else 0
            if k == 0 or owner[k] < MIN_OBJECT_SHARE * len(crop.rows):
                counts["background"] += 1
                continue
            category = scene.objects[k - 1].shape.category
            labels = sample_labels(crop, pixel_index=pixel_index, ground_truth=frame.ground_truth)
            records.append(
                {
                    "shape_id": f"scan_{seed}_o{k}_v{view}",
                    "semantic class": category,
                    "affordance": category_affordances(category),
                    "partial": {0: {"coordinate": crop.normalised, "label": labels}},
                }
            )
            counts["records"] += 1
            counts[f"up_{crop.up_source}"] = counts.get(f"up_{crop.up_source}", 0) + 1
    return records, counts


def _scan_chunk(
    cfg: ScanConfig, indices: list[int]
) -> list[tuple[list[dict[str, Any]], dict[str, int]]]:
    from afford_logs.model.threads import one_blas_thread

    with one_blas_thread():  # the localizer's small products (see one_blas_thread)
        return [scan_scene(cfg, i) for i in indices]


def generate_scan_dataset(
    out_dir: str | Path,
    *,
    scenes: int,
    seed: int = 0,
    views: int = 4,
    points: int = 2048,
    workers: int = 1,
    progress: bool = True,
    width: int = 640,
    height: int = 480,
) -> dict[str, Any]:
    """Write ``partial_view_{train,val,test}_data.pkl`` of scan crops into ``out_dir``.

    See the module docstring. Returns a JSON-able summary (also written to
    ``synth_scan.json``): scenes, views, crops, records and background crops left out, per
    split and category, the scene seeds, the fraction of points per label and per up source,
    seconds (the per-up-source counts are ``up_<source>``). The result does not depend on
    ``workers``. ``width`` x ``height``: the depth resolution (a D435's 640x480 by default).
    """
    from afford_logs.atomic import atomic_output
    from afford_logs.data.datasets import SPLITS, assign_splits, summary_file, write_split

    if scenes < 1 or views < 1 or points < 16 or workers < 1:
        raise ConfigError(
            "need scenes >= 1, views >= 1, points >= 16 and workers >= 1 "
            f"(got {scenes}, {views}, {points}, {workers})"
        )
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    cfg = ScanConfig(
        scenes=scenes, seed=seed, views=views, points=points, width=width, height=height
    )
    split_of = assign_splits(["scene"] * scenes, seed=seed)  # by scene: none in two splits
    by_split: dict[str, list[dict[str, Any]]] = {s: [] for s in SPLITS}
    totals = {"views": 0, "crops": 0, "records": 0, "background": 0}
    label_counts = np.zeros(len(AFFORDANCES), np.int64)
    categories: dict[str, int] = {}
    make = functools.partial(_scan_chunk, cfg)
    made = map_chunks(
        make, scenes, chunk=4, workers=workers, desc="synth scan", unit="scene", progress=progress
    )
    for i, (records, counts) in made:
        for key, value in counts.items():
            totals[key] = totals.get(key, 0) + value
        for rec in records:
            by_split[split_of[i]].append(rec)
            label_counts += np.bincount(rec["partial"][0]["label"], minlength=len(AFFORDANCES))
            categories[rec["semantic class"]] = categories.get(rec["semantic class"], 0) + 1
    files = {}
    for split in SPLITS:
        name = f"partial_view_{split}_data.pkl"
        write_split(out / name, by_split[split])
        files[name] = len(by_split[split])
    total = max(int(label_counts.sum()), 1)
    summary: dict[str, Any] = {
        "out_dir": str(out),
        "task": "scan",
        "scenes": scenes,
        "seed": seed,
        "scene_seeds": [scene_seed(seed, 0), scene_seed(seed, scenes - 1)],
        "points": points,
        **totals,
        "splits": {s: split_of.count(s) for s in SPLITS},
        "files": files,
        "categories": dict(sorted(categories.items())),
        "label_names": list(AFFORDANCES),
        "partial_label_fractions": {
            name: float(c) / total for name, c in zip(AFFORDANCES, label_counts, strict=True)
        },
        "seconds": round(time.perf_counter() - t0, 2),
    }
    with atomic_output(out / summary_file("scan"), force=True) as tmp:
        tmp.write_text(json.dumps(summary, indent=2) + "\n")
    return summary
