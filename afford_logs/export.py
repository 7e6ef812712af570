"""``export``: harvest the localized, sampled object crops of a recording as dataset records.

Each tracked object becomes one record of OpenAD's partial-view schema (a partial view is what
one camera sees of an object, which is what a crop is): ``shape_id`` ``<recording>/obj<id>``,
``semantic class`` ``unknown``, and one view per frame it was seen in, keyed ``f<frame index>``,
holding the 2048 sampled points in the object frame, normalised exactly as for the model, and
their labels: the recording's ground truth when it carries ground-truth topics (a synthetic
recording, or a user's own labelled one: docs/recordings.md), each point the class of its
depth pixel, else all ``none`` until someone annotates them. Beside the pickle, ``export_index.json`` says
where every view came from (frame, stamps, object id, and centroid, scale and ``R_cam_object``
to undo the normalisation: ``p_cam = centroid + scale * R_cam_object @ p``) so that
annotations can be carried back to the recording.
"""

from __future__ import annotations

import json
import time
from itertools import islice
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from afford_logs.atomic import atomic_output
from afford_logs.errors import OutputError, RecordingError
from afford_logs.geometry.crops import sample_labels
from afford_logs.geometry.localize import LocalizeConfig
from afford_logs.geometry.sample import NUM_POINTS
from afford_logs.labels import NONE_ID
from afford_logs.types import DepthFrame, ObjectCrop

SPLITS = ("train", "val", "test")


def export_recording(
    *,
    src: str | Path,
    out_dir: str | Path,
    split: str = "train",
    stride: int = 1,
    max_frames: int | None = None,
    num_points: int = NUM_POINTS,
    force: bool = False,
    progress: bool = True,
    localize: LocalizeConfig | None = None,
) -> dict[str, Any]:
    """Write ``partial_view_<split>_data.pkl`` and ``export_index.json`` into ``out_dir``.

    Returns a summary: src, frames, objects (records), views, labelled_views (those labelled
    from the recording's ground truth), paths (pkl, index), objects_per_frame, median_ms
    (deproject, localize, sample), wall_s. Raises RecordingError /
    LayoutError on a bad recording, OutputError when the files exist and ``force`` is false.
    """
    from tqdm import tqdm

    from afford_logs.data.datasets import write_split
    from afford_logs.geometry.crops import FrameCropper
    from afford_logs.io.bags import open_recording

    if stride < 1:
        raise RecordingError(f"--stride must be >= 1, got {stride}")
    if max_frames is not None and max_frames < 1:
        raise RecordingError(f"--max-frames must be >= 1, got {max_frames}")
    started = time.perf_counter()
    src = Path(src)
    out, pkl, index_path = _output_paths(Path(out_dir), split=split, force=force)
    cropper = FrameCropper(localize=localize, num_points=num_points)
    dataset = _Dataset(src=src)
    with open_recording(src) as rec:
        frames = islice(rec.depth_frames(stride=stride), max_frames)
        for frame in tqdm(frames, unit="frame", desc="export", disable=not progress, leave=False):
            timings: dict[str, float] = {}
            _, pixel_index, crops = cropper.crops(frame, timings)
            dataset.add_frame(frame, crops, pixel_index, timings)
    if dataset.frames == 0:
        raise RecordingError(f"{src} has no depth frames to export")
    out.mkdir(parents=True, exist_ok=True)
    write_split(pkl, list(dataset.records.values()))
    with atomic_output(index_path, force=True) as tmp:
        tmp.write_text(json.dumps({"recording": src.name, "views": dataset.index}))
    return {
        "src": str(src),
        "frames": dataset.frames,
        "objects": len(dataset.records),
        "views": len(dataset.index),
        "labelled_views": dataset.labelled,
        "pkl": str(pkl),
        "index": str(index_path),
        "objects_per_frame": dataset.objects_per_frame,
        "median_ms": {k: float(np.median(v)) for k, v in dataset.stage_ms.items()},
        "wall_s": time.perf_counter() - started,
    }


def _output_paths(out: Path, *, split: str, force: bool) -> tuple[Path, Path, Path]:
    """Return (folder, pickle, index) of an export; OutputError when they may not be written."""
    if split not in SPLITS:
        raise OutputError(f"split {split!r} is not one of {', '.join(SPLITS)}")
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out} exists and is not a folder")
    pkl = out / f"partial_view_{split}_data.pkl"
    index_path = out / "export_index.json"
    for p in (pkl, index_path):
        if p.exists() and not force:
            raise OutputError(f"{p} exists: pass --force to overwrite it")
    return out, pkl, index_path


class _Dataset:
    """The records (one per tracked object, a view per frame) and index of an export."""

    def __init__(self, *, src: Path) -> None:
        self.src = src
        self.records: dict[int, dict[str, Any]] = {}
        self.index: list[dict[str, Any]] = []
        self.frames = 0
        self.objects_per_frame: list[int] = []
        self.stage_ms: dict[str, list[float]] = {}  # stage -> ms per frame (the run summary)
        self.labelled = 0  # views whose labels come from the recording's ground truth

    def add_frame(
        self,
        frame: DepthFrame,
        crops: list[ObjectCrop],
        pixel_index: NDArray[np.int64],
        timings_ms: dict[str, float],
    ) -> None:
        """Add a view of each object cropped from ``frame`` (``pixel_index`` of its points)."""
        self.frames += 1
        self.objects_per_frame.append(len(crops))
        for stage, ms in timings_ms.items():
            self.stage_ms.setdefault(stage, []).append(ms)
        view = f"f{frame.index:06d}"
        for crop in crops:
            shape_id = f"{self.src.stem}/obj{crop.id}"
            record = self.records.setdefault(
                crop.id,
                {
                    "shape_id": shape_id,
                    "semantic class": "unknown",
                    "affordance": [],
                    "partial": {},
                },
            )
            if frame.ground_truth is not None:  # a labelled recording: its labels per point
                labels = sample_labels(
                    crop, pixel_index=pixel_index, ground_truth=frame.ground_truth
                )
                self.labelled += 1
            else:
                labels = np.full(len(crop.sample), NONE_ID, np.uint8)
            record["partial"][view] = {
                "coordinate": crop.normalised.astype(np.float32),
                "label": labels,
            }
            self.index.append(
                {
                    "shape_id": shape_id,
                    "view": view,
                    "recording": self.src.name,
                    "frame_index": frame.index,
                    "stamp_ns": frame.stamp_ns,
                    "log_time_ns": frame.log_time_ns,
                    "frame_id": frame.frame_id,
                    "object_id": crop.id,
                    "point_count": len(crop.rows),
                    "centroid": [float(v) for v in crop.centroid],
                    "scale": float(crop.scale),
                    "R_cam_object": np.asarray(crop.R_cam_object).round(7).tolist(),
                    "up_source": str(crop.up_source),
                    "pixel_index": pixel_index[crop.rows[crop.sample]].tolist(),
                }
            )
