"""Helpers shared by the click commands: error mapping and option types."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import Any, TypeVar

import click

from afford_logs.errors import AffordLogsError

F = TypeVar("F", bound=Callable[..., Any])


def handle_errors(func: F) -> F:
    """Turn an :class:`AffordLogsError` into a one-line message and exit code 1."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except AffordLogsError as err:
            click.echo(f"error: {err}", err=True)
            sys.exit(1)
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            sys.exit(130)

    return wrapper  # type: ignore[return-value]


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
