"""``make demo``: run the main job on an embedded default, end to end, and say where to look."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from afford_logs.errors import AffordLogsError

OUT = Path("demo-out")


def run_demo(out_dir: Path) -> None:
    """Generate a small synthetic affordance dataset and print its label statistics."""
    from afford_logs.data.datasets import generate_dataset

    out_dir.mkdir(parents=True, exist_ok=True)
    click.echo(f"[1/1] synthetic affordance dataset (60 shapes) -> {out_dir / 'dataset'}")
    summary = generate_dataset(out_dir / "dataset", shapes=60, seed=0, progress=True)
    click.echo(summary)


def main() -> None:
    try:
        run_demo(OUT)
    except AffordLogsError as err:
        click.echo(f"error: {err}", err=True)
        sys.exit(1)


if __name__ == "__main__":
    main()
