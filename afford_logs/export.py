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

import contextlib
import json
import tempfile
import time
from collections.abc import Iterator
from itertools import islice
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from numpy.typing import NDArray

from afford_logs.atomic import atomic_output, check_not_input
from afford_logs.data.datasets import LazyDict, stream_records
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

    Memory stays flat however long the recording is: each view goes to a spool file of its
    object as it is cropped, the index is written as it goes, and the pickle is written from
    the spool object by object at the end. Both files appear together, or neither does (and
    a folder made for them is removed again).

    Returns a summary: src, frames, objects (records), views, labelled_views (those labelled
    from the recording's ground truth), paths (pkl, index), objects_per_frame, median_ms
    (deproject, localize, sample), wall_s. Raises RecordingError / LayoutError on a bad
    recording, OutputError when the files exist and ``force`` is false, or ``out_dir`` is the
    input recording or inside it.
    """
    from tqdm import tqdm

    from afford_logs.geometry.crops import FrameCropper
    from afford_logs.io.bags import open_recording
    from afford_logs.model.threads import one_blas_thread

    if stride < 1:
        raise RecordingError(f"--stride must be >= 1, got {stride}")
    if max_frames is not None and max_frames < 1:
        raise RecordingError(f"--max-frames must be >= 1, got {max_frames}")
    started = time.perf_counter()
    src = Path(src)
    out, pkl, index_path = _output_paths(Path(out_dir), split=split, force=force, src=src)
    cropper = FrameCropper(localize=localize, num_points=num_points, map_back=False)
    made = [p for p in (out, *out.parents) if not p.exists()]  # removed again on failure
    try:
        out.mkdir(parents=True, exist_ok=True)
        with (
            one_blas_thread(),
            open_recording(src) as rec,
            atomic_output(index_path, force=force, inputs=[src]) as index_tmp,
            tempfile.TemporaryDirectory(
                prefix=".export-spool-", suffix=".partial", dir=out
            ) as spool,
            index_tmp.open("w") as index_file,
        ):
            dataset = _Dataset(src=src, spool=Path(spool), index=index_file)
            frames = islice(rec.depth_frames(stride=stride), max_frames)
            for frame in tqdm(
                frames, unit="frame", desc="export", disable=not progress, leave=False
            ):
                timings: dict[str, float] = {}
                _, pixel_index, crops = cropper.crops(frame, timings)
                dataset.add_frame(frame, crops, pixel_index, timings)
            if dataset.frames == 0:
                raise RecordingError(f"{src} has no depth frames to export")
            dataset.finish_index()
            with atomic_output(pkl, force=force, inputs=[src]) as pkl_tmp, pkl_tmp.open("wb") as f:
                stream_records(f, dataset.records())
    except BaseException:
        for folder in made:  # innermost first; only the ones this run made, if still empty
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise
    return {
        "src": str(src),
        "frames": dataset.frames,
        "objects": len(dataset.objects),
        "views": dataset.views,
        "labelled_views": dataset.labelled,
        "pkl": str(pkl),
        "index": str(index_path),
        "objects_per_frame": dataset.objects_per_frame,
        "median_ms": {k: float(np.median(v)) for k, v in dataset.stage_ms.items()},
        "wall_s": time.perf_counter() - started,
    }


def _output_paths(out: Path, *, split: str, force: bool, src: Path) -> tuple[Path, Path, Path]:
    """Return (folder, pickle, index) of an export; OutputError when they may not be written."""
    if split not in SPLITS:
        raise OutputError(f"split {split!r} is not one of {', '.join(SPLITS)}")
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out} exists and is not a folder")
    check_not_input(out, inputs=[src])
    pkl = out / f"partial_view_{split}_data.pkl"
    index_path = out / "export_index.json"
    for p in (pkl, index_path):
        if p.exists() and not force:
            raise OutputError(f"{p} exists: pass --force to overwrite it")
        if p.is_dir():
            raise OutputError(f"{p} is a folder; --force replaces files only, never a folder")
    return out, pkl, index_path


class _Dataset:
    """The records (one per tracked object, a view per frame) and index of an export.

    Views go to ``spool`` (one file per object, arrays appended with ``np.save``) and index
    entries to ``index`` as they come, so nothing here grows with the recording's length
    but the per-frame counts of the run summary.
    """

    def __init__(self, *, src: Path, spool: Path, index: TextIO) -> None:
        self.src = src
        self.spool = spool
        self.index = index
        self.objects: dict[int, str] = {}  # object id -> shape_id, in order of appearance
        self.frames = 0
        self.views = 0
        self.objects_per_frame: list[int] = []
        self.stage_ms: dict[str, list[float]] = {}  # stage -> ms per frame (the run summary)
        self.labelled = 0  # views whose labels come from the recording's ground truth
        index.write(json.dumps({"recording": src.name})[:-1] + ', "views": [')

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
            shape_id = self.objects.setdefault(crop.id, f"{self.src.stem}/obj{crop.id}")
            if frame.ground_truth is not None:  # a labelled recording: its labels per point
                labels = sample_labels(
                    crop, pixel_index=pixel_index, ground_truth=frame.ground_truth
                )
                self.labelled += 1
            else:
                labels = np.full(len(crop.sample), NONE_ID, np.uint8)
            with (self.spool / f"{crop.id}.npy").open("ab") as f:
                np.save(f, np.array(view))
                np.save(f, crop.normalised.astype(np.float32))
                np.save(f, np.asarray(labels, np.uint8))
            entry = {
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
            self.index.write(("" if self.views == 0 else ", ") + json.dumps(entry))
            self.views += 1

    def finish_index(self) -> None:
        """Close the index's JSON (``{"recording": ..., "views": [...]}``)."""
        self.index.write("]}")

    def records(self) -> Iterator[list[tuple[str, Any]]]:
        """Each object's record, its views read back from the spool one at a time."""
        for object_id, shape_id in self.objects.items():
            yield [
                ("shape_id", shape_id),
                ("semantic class", "unknown"),
                ("affordance", []),
                ("partial", LazyDict(self._views(object_id))),
            ]

    def _views(self, object_id: int) -> Iterator[tuple[str, dict[str, Any]]]:
        with (self.spool / f"{object_id}.npy").open("rb") as f:
            while f.peek(1):  # empty at the end of the spool
                view = str(np.load(f))
                coordinate, label = np.load(f), np.load(f)
                yield view, {"coordinate": coordinate, "label": label}
