"""``afford-logs synth``: synthetic affordance shapes, datasets, galleries and recordings."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from afford_logs.cli.common import (
    choice_option,
    count_option,
    force_option,
    handle_errors,
    quiet_option,
    seed_option,
)
from afford_logs.cli.synth_recording import recording
from afford_logs.data.datasets import GENERATE_TASKS, SIDES


def format_scan_summary(summary: dict[str, Any]) -> str:
    """Render the counts and per-label point fractions of a scan dataset summary."""
    ups = ", ".join(
        f"{k[3:]} {v}" for k, v in summary.items() if k.startswith("up_") and isinstance(v, int)
    )
    lines = [
        f"{summary['scenes']} scenes x {summary['views'] // summary['scenes']} views (scene seeds "
        f"{summary['scene_seeds'][0]}..{summary['scene_seeds'][1]}) in {summary['seconds']:.1f} s "
        f"-> {summary['out_dir']}",
        f"crops {summary['crops']}: {summary['records']} records, {summary['background']} "
        "mostly background left out",
        f"object frame up from: {ups or 'no records'}",
        "splits (scenes): " + ", ".join(f"{k} {v}" for k, v in summary["splits"].items()),
        "records: " + ", ".join(f"{k} {v}" for k, v in summary["files"].items()),
        "",
        f"{'label':<12}  {'scan %':>7}",
        "-" * 21,
    ]
    for name, share in summary["partial_label_fractions"].items():
        lines.append(f"{name:<12}  {100 * share:>7.2f}")
    return "\n".join(lines)


def format_label_table(summary: dict[str, Any]) -> str:
    """Render the per-label point fractions of a :func:`generate_dataset` summary as a table."""
    names = summary["label_names"]
    full = summary["label_fractions"]
    part = summary.get("partial_label_fractions")
    width = max(len(n) for n in names)
    lines = [
        f"{summary['shapes']} shapes (seed {summary['seed']}, task {summary['task']}) "
        f"in {summary['seconds']:.1f} s -> {summary['out_dir']}"
    ]
    lines.append("splits: " + ", ".join(f"{k} {v}" for k, v in summary["splits"].items()))
    if summary.get("sides"):
        lines.append(
            f"partial views: {summary['views']} per shape, objects that face their user seen "
            + (
                "within 75 degrees of their front"
                if summary["sides"] == "front"
                else "from every side"
            )
            + f" (--sides {summary['sides']})"
        )
    header = f"{'label':<{width}}  {'full %':>7}" + (f"  {'partial %':>9}" if part else "")
    lines += ["", header, "-" * len(header)]
    for name in names:
        if not part and full[name] == 0.0:
            continue  # parts task: skip parts of categories not drawn
        row = f"{name:<{width}}  {100 * full[name]:>7.2f}"
        if part:
            row += f"  {100 * part[name]:>9.2f}"
        lines.append(row)
    return "\n".join(lines)


@click.group("synth")
def synth() -> None:
    """Synthetic affordance shapes, datasets and recordings.

    \b
    afford-logs synth dataset data/synth --shapes 1000 --seed 0
    afford-logs synth dataset data/parts --shapes 3000 --task parts
    afford-logs synth dataset data/scan --task scan --scenes 500 --workers 2
    afford-logs synth preview shapes.png
    """


@synth.command("dataset")
@click.argument("out_dir", type=click.Path(file_okay=False, path_type=Path))
@count_option("--shapes", default=1000, help="Number of shapes; shape i is category i mod C.")
@seed_option("Dataset seed; shape i is generated from (seed, i).")
@choice_option(
    "--task",
    GENERATE_TASKS,
    default="affordance",
    help="affordance: full_shape_* and partial_view_* files (OpenAD schema); "
    "parts: part_* files and part_names.json for teacher pre-training; "
    "scan: partial_view_* files of object crops cut from rendered tabletop scenes by infer's "
    "localizer (--scenes).",
)
@count_option("--points", default=2048, low=16, help="Points per cloud.")
@count_option(
    "--views",
    default=4,
    help="Partial views per shape (affordance), camera views per scene (scan).",
)
@count_option("--scenes", default=100, help="Rendered tabletop scenes (scan task).")
@choice_option(
    "--sides",
    SIDES,
    default="any",
    help="Partial views of the objects that face their user (display, clock, laptop, fridge, "
    "microwave, dishwasher, storage furniture): any = from every side, their backs (all none) "
    "included, as a robot moving around a room sees them; front = within 75 degrees of their "
    "front (the datasets made before this option). Other objects are seen from every side "
    "either way (affordance task).",
)
@count_option(
    "--workers",
    default=1,
    help="Processes generating shapes (the result does not depend on it).",
)
@force_option("Replace dataset files already in OUT_DIR.")
@quiet_option
@handle_errors
def dataset(out_dir: Path, task: str, force: bool, quiet: bool, **options: Any) -> None:
    """Write a synthetic affordance dataset of procedural shapes into OUT_DIR.

    Splits are train/val/test 70/10/20, stratified by category (by scene with --task scan).
    Labels are the 19 OpenAD classes (or global part ids with --task parts). Partial views are
    what a D435 on a robot sees (0.4-1.5 m, its depth noise and holes; docs/shapes.md). --task
    scan renders --scenes tabletop scenes, --views robot views of each (20-70 degrees, 0.4-1.5
    m), and crops them with infer's localizer, in the object frame. Prints the fraction of
    points per label.
    """
    from afford_logs.data.datasets import dataset_files, generate_dataset
    from afford_logs.errors import OutputError

    existing = [n for n in dataset_files(task) if (out_dir / n).exists()]
    if existing and not force:
        raise OutputError(f"{out_dir / existing[0]}: exists; pass --force to replace the dataset")
    scenes = options.pop("scenes")
    sides = options.pop("sides")
    if task == "scan":
        from afford_logs.data.scan import generate_scan_dataset

        options.pop("shapes")
        summary = generate_scan_dataset(out_dir, scenes=scenes, progress=not quiet, **options)
        click.echo(format_scan_summary(summary))
        return
    # the other options are generate_dataset's keyword arguments, by name
    summary = generate_dataset(out_dir, task=task, sides=sides, progress=not quiet, **options)
    click.echo(format_label_table(summary))


@synth.command("preview")
@click.argument("out_png", type=click.Path(dir_okay=False, path_type=Path))
@seed_option("Seed of the shapes drawn.")
@count_option(
    "--points",
    default=16000,
    low=100,
    help="Surface samples per shape before hidden-point removal (without --model).",
)
@click.option(
    "--categories",
    default=None,
    help="Comma-separated categories (default: all 23 AffordanceNet categories).",
)
@click.option(
    "--model",
    default=None,
    metavar="CKPT|default",
    help="Draw ground truth next to this checkpoint's prediction for each shape "
    "('default': the shipped model). The model sees 2048-point full-shape samples.",
)
@choice_option(
    "--labels",
    ["seen", "synonyms"],
    default="seen",
    help="Query words with --model: the 19 class names, or OpenAD's synonyms.",
)
@force_option("Replace OUT_PNG if it exists.")
@handle_errors
def preview(
    out_png: Path,
    seed: int,
    points: int,
    categories: str | None,
    model: str | None,
    labels: str,
    force: bool,
) -> None:
    """Draw a gallery PNG: one random shape per category, points coloured by affordance.

    With --model, each shape is drawn twice side by side: ground truth and the model's
    prediction, with the shape's point accuracy and IoU (see docs/predictions.md).

    \b
    afford-logs synth preview shapes.png
    afford-logs synth preview predictions.png --model default --seed 2026
    """
    from afford_logs.data.gallery import render_gallery, render_prediction_gallery
    from afford_logs.data.shapes import CATEGORIES

    cats = (
        CATEGORIES
        if categories is None
        else tuple(c.strip() for c in categories.split(",") if c.strip())
    )
    if model is None:
        path = render_gallery(out_png, seed=seed, points=points, categories=cats, force=force)
        click.echo(f"wrote {path} ({len(cats)} shapes)")
        return
    from afford_logs.predict import class_id_predictor

    ckpt = None if model == "default" else Path(model)
    name = "shipped model" if ckpt is None else ckpt.name
    summary = render_prediction_gallery(
        out_png,
        predict=class_id_predictor(model=ckpt, labels=labels),
        seed=seed,
        categories=cats,
        title=f"ground truth | prediction of {name} ({labels} labels), seed {seed}",
        force=force,
    )
    click.echo(
        f"wrote {summary['out']} ({len(cats)} shapes): point accuracy "
        f"{summary['mean_Acc']:.1%}, per-shape IoU {summary['mean_mIoU']:.1%}"
    )


synth.add_command(recording)
