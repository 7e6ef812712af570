"""CLI options that several commands take are declared once (cli/common.py): one type, one
default, one flag spelling wherever they appear."""

from __future__ import annotations

from collections import defaultdict

import click
import pytest

from afford_logs.cli.main import main


def _commands() -> dict[str, click.Command]:
    ctx = click.Context(main)
    out: dict[str, click.Command] = {}
    for name in main.list_commands(ctx):
        cmd = main.get_command(ctx, name)
        assert cmd is not None
        if isinstance(cmd, click.Group):
            for sub in cmd.list_commands(ctx):
                out[f"{name} {sub}"] = cmd.get_command(ctx, sub)  # type: ignore[assignment]
        else:
            out[name] = cmd
    return out


def _shape(param: click.Parameter) -> tuple[object, ...]:
    """What must agree between two commands' copies of an option (help may differ)."""
    t = param.type
    kind = (type(t).__name__, getattr(t, "min", None), getattr(t, "dir_okay", None))
    return (tuple(param.opts), kind, param.default, getattr(param, "is_flag", False))


# (--data is not among them: eval reads one dataset folder, train several DIR[:TASK] sources)
SHARED = [
    "stride",
    "max_frames",
    "force",
    "quiet",
    "seed",
    "clip_checkpoint",
    "as_json",
    "depth_topic",
    "model",
    "localize",
]


@pytest.mark.parametrize("name", SHARED)
def test_shared_options_agree_across_commands(name: str) -> None:
    by_shape: dict[tuple[object, ...], list[str]] = defaultdict(list)
    for cmd_name, cmd in _commands().items():
        for param in cmd.params:
            if param.name == name and not (cmd_name == "synth preview" and name == "model"):
                by_shape[_shape(param)].append(cmd_name)
    users = [c for cmds in by_shape.values() for c in cmds]
    assert len(users) >= 2, f"--{name} is not shared: {users}"
    assert len(by_shape) == 1, f"--{name} differs between commands: {dict(by_shape)}"


def test_quiet_has_one_help_text() -> None:
    helps = {p.help for c in _commands().values() for p in c.params if p.name == "quiet"}
    assert helps == {"No progress bar."}


def test_train_choices_are_the_library_sets() -> None:
    """cli/train.py spells its choices out (the library modules import torch; --help must not)."""
    from afford_logs.data.datasets import AFFORDANCE_TASKS
    from afford_logs.model.backbones import BACKBONES
    from afford_logs.model.text import TEXT_ENCODERS
    from afford_logs.train import MODES

    choices = {
        p.name: tuple(p.type.choices)
        for p in _commands()["train"].params
        if isinstance(p.type, click.Choice)
    }
    assert choices["mode"] == MODES and choices["backbone"] == BACKBONES
    assert choices["text_encoder"] == TEXT_ENCODERS and choices["task"] == AFFORDANCE_TASKS
