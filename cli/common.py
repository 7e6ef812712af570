"""Helpers shared by the click commands: error mapping and the options several commands take.

Each option that more than one command has is declared once here, with one type and one
default; a command passes its own ``help`` where the option does something particular there
(``--force`` names what it replaces, ``--stride`` what happens to the skipped frames).
"""

from __future__ import annotations

import atexit
import functools
import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import click

from afford_logs.errors import AffordLogsError
from afford_logs.interrupts import Terminated, exit_code, interrupt_behind

F = TypeVar("F", bound=Callable[..., Any])
Decorator = Callable[[F], F]

#: where the root command keeps ``--debug`` (``ctx.meta``); AFFORD_LOGS_DEBUG=1 does the same
DEBUG_KEY = "afford_logs.debug"
#: the start of the last-resort message: an error afford-logs did not expect (a bug)
UNEXPECTED = "error: unexpected"


def debug_enabled() -> bool:
    """``afford-logs --debug`` was given (or AFFORD_LOGS_DEBUG=1): show tracebacks."""
    ctx = click.get_current_context(silent=True)
    if ctx is not None and ctx.find_root().meta.get(DEBUG_KEY):
        return True
    return os.environ.get("AFFORD_LOGS_DEBUG", "") not in ("", "0")


def one_line(err: BaseException, *, limit: int | None = None) -> str:
    """The message of ``err`` on one line (at most ``limit`` characters)."""
    return " ".join(str(err).split())[:limit]


def interrupted(interrupt: KeyboardInterrupt) -> None:
    """Say which signal stopped the command and exit with 130 (Ctrl-C) or 128 + signal."""
    what = f"terminated by {interrupt}" if isinstance(interrupt, Terminated) else "interrupted"
    click.echo(f"{what}; temporary outputs removed", err=True)
    # About half of convert's Ctrl-Cs ended by SIGINT itself (status -2) instead of the status
    # given to sys.exit, though the interrupt was caught (CPython does so when a Ctrl-C passed
    # through exec()'d code, as rosbags' generated message classes are): run the exit hooks
    # and leave with the status.
    # Not with Rerun loaded: its file sink finishes (and removes) its temporary .rrd in the
    # interpreter's own shutdown.
    if type(interrupt) is KeyboardInterrupt and "rerun" not in sys.modules:
        atexit._run_exitfuncs()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(exit_code(interrupt))
    sys.exit(exit_code(interrupt))


def handle_errors(func: F) -> F:
    """Turn an :class:`AffordLogsError` into a one-line message and exit code 1.

    Anything else is a bug of afford-logs: one line naming it and ``--debug`` (which re-raises
    it, traceback and all). Ctrl-C, SIGTERM and SIGHUP exit with 130, 143 and 129, after the
    temporary outputs have been removed on the way out.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except AffordLogsError as err:
            click.echo(f"error: {one_line(err)}", err=True)
            sys.exit(1)
        except KeyboardInterrupt as interrupt:
            interrupted(interrupt)
        except (click.exceptions.Exit, click.ClickException, click.Abort):
            raise  # click's own: usage errors, --help
        except Exception as err:
            interrupt = interrupt_behind(err)
            if interrupt is not None:  # an interrupt that came out of a clean-up as another error
                interrupted(interrupt)
            if debug_enabled():
                raise
            text = one_line(err, limit=300)
            click.echo(
                f"{UNEXPECTED} {type(err).__name__}{': ' + text if text else ''} "
                "(a bug in afford-logs; run with --debug for the traceback)",
                err=True,
            )
            sys.exit(1)

    return wrapper  # type: ignore[return-value]


class FiniteFloat(click.FloatRange):
    """A float option that refuses nan and inf (and, like FloatRange, values out of range).

    click's FloatRange lets ``nan`` through (every comparison with it is false) and ``inf``
    through an open upper end; a run with either writes nonsense instead of failing.
    """

    name = "number"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        number = click.types.FloatParamType.convert(self, value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return super().convert(number, param, ctx)


def finite_float(
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> FiniteFloat:
    """The click type of a finite number in [low, high] (an end open when asked)."""
    return FiniteFloat(low, high, min_open=low_open, max_open=high_open)


#: a TCP port number
PORT = click.IntRange(1, 65535)


def choice_option(
    name: str, choices: Sequence[str], *, default: str | None, help: str | None = None
) -> Decorator:
    """An option taking one of ``choices``; its default, when it has one, shown in --help."""
    return click.option(
        name,
        type=click.Choice(list(choices)),
        default=default,
        show_default=default is not None,
        help=help,
    )


def count_option(
    name: str, *, default: int | None, low: int = 1, help: str | None = None
) -> Decorator:
    """An integer option of at least ``low``; its default, when it has one, shown in --help."""
    return click.option(
        name,
        default=default,
        show_default=True if default is not None else None,
        type=click.IntRange(min=low),
        help=help,
    )


def file_option(*decls: str, help: str, required: bool = False) -> Decorator:
    """A path option naming a file (an existing folder is refused), None when not given."""
    return click.option(
        *decls, required=required, type=click.Path(dir_okay=False, path_type=str), help=help
    )


def output_option(help: str) -> Decorator:
    """``-o/--output``: the output file, required."""
    return click.option("-o", "--output", required=True, type=click.Path(path_type=str), help=help)


def data_option(help: str) -> Decorator:
    """``--data``: a dataset folder with the OpenAD pkl splits, required."""
    return click.option(
        "--data", required=True, type=click.Path(file_okay=False, path_type=str), help=help
    )


def force_option(help: str) -> Decorator:
    """``--force``: replace an output that exists; ``help`` says which."""
    return click.option("--force", is_flag=True, help=help)


def json_option(help: str) -> Decorator:
    """``--json`` (as ``as_json``): print the result as JSON instead of a table."""
    return click.option("--json", "as_json", is_flag=True, help=help)


quiet_option: Decorator = click.option("--quiet", is_flag=True, help="No progress bar.")
"""``--quiet``: no progress bar."""


def switch_option(name: str, *, help: str) -> Decorator:
    """``--NAME/--no-NAME``: a switch that is on unless turned off, its default in --help."""
    flag = name.removeprefix("--")
    return click.option(f"--{flag}/--no-{flag}", default=True, show_default=True, help=help)


def stride_option(help: str) -> Decorator:
    """``--stride N``: every N-th depth frame; ``help`` says what happens to the others."""
    return count_option("--stride", default=1, help=help)


def max_frames_option(help: str) -> Decorator:
    """``--max-frames N``: stop after N frames (None: all)."""
    return count_option("--max-frames", default=None, help=help)


def seed_option(help: str | None = None) -> Decorator:
    """``--seed``: an integer seed, 0 by default."""
    return click.option(
        "--seed", default=0, show_default=True, type=click.IntRange(0, 2**63 - 1), help=help
    )


def device_option(help: str | None = None, *, choices: Sequence[str] | None = None) -> Decorator:
    """``--device``: where the model runs (cpu by default); ``choices`` to close the set."""
    return click.option(
        "--device",
        default="cpu",
        show_default=True,
        type=click.Choice(list(choices)) if choices else None,
        help=help,
    )


def runtime_option(help: str | None = None) -> Decorator:
    """``--runtime``: which implementation runs the model (auto: numpy where it can)."""
    return click.option(
        "--runtime",
        type=click.Choice(["auto", "numpy", "torch"]),
        default="auto",
        show_default=True,
        help=help
        or "What runs the model: numpy (the student with the cosine head, on the CPU: starts "
        "without importing torch) or torch (every model, CPU or CUDA); auto takes numpy where "
        "it runs the checkpoint. The two agree to float rounding.",
    )


def model_option(help: str) -> Decorator:
    """``--model CKPT``: a checkpoint of ``afford-logs train`` (None: the shipped model)."""
    return file_option("--model", help=help)


def checkpoint_path(value: str) -> str:
    """A checkpoint argument: ``shipped`` is the model infer uses by default, else a path."""
    if value != "shipped":
        return value
    from afford_logs.model.runtime import default_checkpoint_path

    return str(default_checkpoint_path())


def labels_option(
    help: str, *, default: str | None = None, openad_default: bool = False
) -> Decorator:
    """``--labels``: free-text labels, comma separated; required when there is no default.

    ``openad_default``: not given means the 18 OpenAD affordances + none (None is passed on,
    the library fills them in: :data:`afford_logs.labels.DEFAULT_QUERY`).
    """
    return click.option(
        "--labels",
        required=default is None and not openad_default,
        default=default,
        show_default=default is not None,
        help=help + (" Default: the 18 OpenAD affordances + none." if openad_default else ""),
    )


clip_checkpoint_option: Decorator = file_option(
    "--clip-checkpoint", help="CLIP checkpoint, for clip models queried with uncached labels."
)
"""``--clip-checkpoint``: the local CLIP file a clip model needs for labels it has not cached."""


def layout_option(help: str, *, choices: Sequence[str], default: str | None = None) -> Decorator:
    """``--layout``: a recording layout by name."""
    return choice_option("--layout", choices, default=default, help=help)


def depth_topic_option(help: str) -> Decorator:
    """``--depth-topic``: one depth topic of the recording (None: every one, or the first)."""
    return click.option("--depth-topic", default=None, help=help)


def localizer_option(func: F) -> F:
    """``--localizer image|dbscan``: passed on as ``localize=LocalizeConfig(localizer=...)``."""
    from afford_logs.geometry.localize import LocalizeConfig, Localizer

    def to_config(ctx: click.Context, param: click.Parameter, value: str) -> LocalizeConfig:
        return LocalizeConfig(localizer=Localizer(value))

    return click.option(
        "--localizer",
        "localize",
        type=click.Choice([k.value for k in Localizer]),
        default=Localizer.IMAGE.value,
        show_default=True,
        callback=to_config,
        help="How objects are found: connected regions of the depth image (image), or "
        "DBSCAN on 1 cm voxels (dbscan, slower).",
    )(func)


def compression_option(func: F) -> F:
    """``--compression lz4|zstd|none`` of the MCAP chunks written (convert, infer)."""
    from afford_logs.io.mcap_chunks import Compression

    return click.option(
        "--compression",
        type=click.Choice([c.value for c in Compression]),
        default=Compression.LZ4.value,
        show_default=True,
        help="Compression of the output MCAP's chunks: lz4 (fast), zstd (smaller, slower) or "
        "none (fastest to write, largest).",
    )(func)


def connect_option(func: F) -> F:
    """``--connect [ADDR]``: stream into a running Rerun viewer (infer, view)."""
    return click.option(
        "--connect",
        "connect",
        is_flag=False,
        flag_value="",
        default=None,
        metavar="[ADDR]",
        help="Stream into a running Rerun viewer as it goes: a port, HOST:PORT or "
        "rerun+http://HOST:PORT/proxy (alone: 127.0.0.1:9876, where `rerun` listens). "
        "Put it after the positional argument.",
    )(func)


RUN_JSON_HELP = (
    "Print the run summary as one JSON object on stdout (keys: docs/json.md); "
    "progress and messages go to stderr."
)


def echo_summary(text: str, summary: dict[str, Any], *, as_json: bool) -> None:
    """Print the human summary, or with ``--json`` (:data:`RUN_JSON_HELP`) the JSON object on
    stdout and the text on stderr (convert, infer, export)."""
    if as_json:
        click.echo(text, err=True)
        click.echo(json.dumps(summary))
    else:
        click.echo(text)
