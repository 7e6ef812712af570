"""``afford-logs export REC OUT_DIR``: object crops of a recording as OpenAD dataset records."""

from __future__ import annotations

from typing import Any

import click

from afford_logs.cli.common import (
    RUN_JSON_HELP,
    choice_option,
    echo_summary,
    force_option,
    handle_errors,
    json_option,
    localizer_option,
    max_frames_option,
    quiet_option,
    stride_option,
)
from afford_logs.data.datasets import SPLITS


@click.command("export")
@click.argument("recording", type=click.Path(path_type=str))
@click.argument("out_dir", type=click.Path(path_type=str))
@choice_option(
    "--split",
    SPLITS,
    default="train",
    help="Split name in the file name (partial_view_<split>_data.pkl).",
)
@stride_option("Use every N-th depth frame.")
@max_frames_option("Stop after N frames.")
@localizer_option
@force_option("Overwrite existing files in OUT_DIR.")
@quiet_option
@json_option(RUN_JSON_HELP)
@handle_errors
def export(recording: str, quiet: bool, as_json: bool, **options: Any) -> None:
    """Localize the objects of RECORDING (any recording `infer` reads, or an MCAP of
    `convert` / `infer`), sample 2048 points per object as for the model (in the object
    frame), and write them to OUT_DIR as OpenAD partial-view records: one record per tracked
    object, one view per frame, labelled from the recording's ground-truth topics when it has
    them (synthetic recordings), else `none` until annotated. export_index.json maps each view
    back to its frame, object id, pixels and object frame.
    """
    from afford_logs.export import export_recording
    from afford_logs.run_summary import export_run

    # the other options are export_recording's keyword arguments, by name
    res = export_recording(src=recording, progress=not quiet, **options)
    text = (
        f"wrote {res['objects']} objects, {res['views']} views from {res['frames']} frames: "
        f"{res['pkl']} (+ {res['index']}); "
        + (
            f"labels from the recording's ground truth ({res['labelled_views']} views)"
            if res["labelled_views"]
            else "labels none (no ground-truth topics)"
        )
    )
    echo_summary(text, export_run(res), as_json=as_json)
