"""``export``: harvest the localized, sampled object crops of a recording as dataset records.

Each tracked object becomes one record of OpenAD's partial-view schema (a partial view is what
one camera sees of an object, which is what a crop is): ``shape_id`` ``<recording>/obj<id>``,
``semantic class`` ``unknown``, and one view per frame it was seen in, keyed ``f<frame index>``,
holding the 2048 sampled points normalised exactly as for the model and labels all ``none``
until someone annotates them. Beside the pickle, ``export_index.json`` says where every view
came from (frame, stamps, object id, centroid and scale to undo the normalisation) so that
annotations can be carried back to the recording.
"""

from __future__ import annotations

import json
from itertools import islice
from pathlib import Path
from typing import Any

import numpy as np

from afford_logs.atomic import atomic_output
from afford_logs.errors import OutputError, RecordingError
from afford_logs.geometry.localize import LocalizeConfig
from afford_logs.geometry.sample import NUM_POINTS
from afford_logs.labels import NONE_ID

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

    Returns a summary: frames, objects (records), views, paths. Raises RecordingError /
    LayoutError on a bad recording, OutputError when the files exist and ``force`` is false.
    """
    from tqdm import tqdm

    from afford_logs.data.datasets import write_split
    from afford_logs.geometry.crops import FrameCropper
    from afford_logs.io.bags import open_recording

    if split not in SPLITS:
        raise OutputError(f"split {split!r} is not one of {', '.join(SPLITS)}")
    if stride < 1:
        raise RecordingError(f"--stride must be >= 1, got {stride}")
    if max_frames is not None and max_frames < 1:
        raise RecordingError(f"--max-frames must be >= 1, got {max_frames}")
    src, out = Path(src), Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out} exists and is not a folder")
    pkl = out / f"partial_view_{split}_data.pkl"
    index_path = out / "export_index.json"
    for p in (pkl, index_path):
        if p.exists() and not force:
            raise OutputError(f"{p} exists: pass --force to overwrite it")
    cropper = FrameCropper(localize=localize, num_points=num_points)
    records: dict[int, dict[str, Any]] = {}
    index: list[dict[str, Any]] = []
    frames = 0
    with open_recording(src) as rec:
        for frame in tqdm(
            islice(rec.depth_frames(stride=stride), max_frames),
            unit="frame",
            desc="export",
            disable=not progress,
            leave=False,
        ):
            frames += 1
            _, pixel_index, crops = cropper.crops(frame)
            for crop in crops:
                view = f"f{frame.index:06d}"
                shape_id = f"{src.stem}/obj{crop.id}"
                rec_entry = records.setdefault(
                    crop.id,
                    {
                        "shape_id": shape_id,
                        "semantic class": "unknown",
                        "affordance": [],
                        "partial": {},
                    },
                )
                rec_entry["partial"][view] = {
                    "coordinate": crop.normalised.astype(np.float32),
                    "label": np.full(num_points, NONE_ID, np.uint8),
                }
                index.append(
                    {
                        "shape_id": shape_id,
                        "view": view,
                        "recording": src.name,
                        "frame_index": frame.index,
                        "stamp_ns": frame.stamp_ns,
                        "log_time_ns": frame.log_time_ns,
                        "frame_id": frame.frame_id,
                        "object_id": crop.id,
                        "point_count": len(crop.rows),
                        "centroid": [float(v) for v in crop.centroid],
                        "scale": float(crop.scale),
                        "pixel_index": pixel_index[crop.rows[crop.sample]].tolist(),
                    }
                )
    if frames == 0:
        raise RecordingError(f"{src} has no depth frames to export")
    out.mkdir(parents=True, exist_ok=True)
    write_split(pkl, list(records.values()))
    with atomic_output(index_path, force=True) as tmp:
        tmp.write_text(json.dumps({"recording": src.name, "views": index}))
    return {
        "frames": frames,
        "objects": len(records),
        "views": len(index),
        "pkl": str(pkl),
        "index": str(index_path),
    }
