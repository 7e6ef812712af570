"""Live viewing: where ``--connect [ADDR]`` and ``--spawn`` stream a run, checked before it starts.

Rerun owns the streaming (its gRPC sink, its spawn); this module turns what a user types into
Rerun's URL and refuses, with one line, what would otherwise fail silently: a viewer that is
not there (Rerun would buffer the frames and drop them at exit) or a native viewer without a
display. Importing it does not import rerun.
"""

from __future__ import annotations

import os
import re
import socket
import sys
from urllib.parse import urlsplit

from afford_logs.errors import ConfigError, OutputError

DEFAULT_PORT = 9876  # Rerun's own default viewer / gRPC port
DEFAULT_URL = f"rerun+http://127.0.0.1:{DEFAULT_PORT}/proxy"
_SCHEMES = ("rerun", "rerun+http", "rerun+https")
_HOST_PORT = re.compile(r"^(?P<host>\[[0-9a-fA-F:]+\]|[A-Za-z0-9.\-]+):(?P<port>\d{1,5})$")


def grpc_url(address: str | None) -> str:
    """Return Rerun's gRPC URL for what follows ``--connect``: nothing (the default viewer),
    a port, ``HOST:PORT`` or a ``rerun+http://HOST:PORT/proxy`` URL (as ``rerun --connect``).

    Raises ConfigError for anything else.
    """
    text = (address or "").strip()
    if not text:
        return DEFAULT_URL
    if text.isdigit():
        return f"rerun+http://127.0.0.1:{_port(text, address=text)}/proxy"
    found = _HOST_PORT.match(text)
    if found:
        return f"rerun+http://{found['host']}:{_port(found['port'], address=text)}/proxy"
    parts = urlsplit(text)
    if parts.scheme in _SCHEMES and parts.hostname:
        if parts.path not in ("", "/", "/proxy"):
            raise ConfigError(f"--connect {text}: a Rerun gRPC URL ends in /proxy")
        port = parts.port if parts.port is not None else DEFAULT_PORT
        host = f"[{parts.hostname}]" if ":" in parts.hostname else parts.hostname
        return f"{parts.scheme}://{host}:{port}/proxy"
    raise ConfigError(
        f"--connect {text}: expected a port, HOST:PORT or rerun+http://HOST:PORT/proxy "
        "(a viewer started with `rerun` listens on 9876)"
    )


def _port(text: str, *, address: str) -> int:
    port = int(text)
    if not 0 < port < 65536:
        raise ConfigError(f"--connect {address}: port {port} is outside 1..65535")
    return port


def check_live(*, connect: str | None, spawn: bool) -> str | None:
    """Check the live-viewing options before a run starts; return the gRPC URL to stream to.

    ``connect``: what followed ``--connect`` ("" for the default viewer), None without it.
    Raises ConfigError (both given, a bad address), OutputError (no viewer listens there,
    ``--spawn`` without a display).
    """
    if spawn and connect is not None:
        raise ConfigError("--spawn and --connect both name a viewer; pick one")
    if spawn:
        require_display()
        return None
    if connect is None:
        return None
    url = grpc_url(connect)
    require_viewer(url)
    return url


def require_viewer(url: str, *, timeout_s: float = 3.0) -> None:
    """Raise OutputError unless something accepts connections at the viewer URL's host:port."""
    parts = urlsplit(url)
    host, port = parts.hostname or "127.0.0.1", parts.port or DEFAULT_PORT
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except OSError as err:
        raise OutputError(
            f"no Rerun viewer listens at {url} ({err.strerror or err}); start one first "
            "(`rerun` for the native viewer, `rerun --serve-web` for a browser) or leave out "
            "--connect"
        ) from None


def require_display() -> None:
    """Raise OutputError when a native viewer cannot open a window (Linux without a display)."""
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise OutputError(
            "--spawn needs a display (no DISPLAY / WAYLAND_DISPLAY set); write an .rrd and "
            "open it elsewhere, use view --serve for the web viewer, or --connect to a viewer "
            "that runs elsewhere"
        )
