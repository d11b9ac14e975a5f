"""Ctrl-C and SIGTERM as exceptions, and a flag for code that a C library runs (a casadi solve).

:func:`install` makes SIGTERM raise :class:`~mavtool.errors.Terminated` (a KeyboardInterrupt,
so every ``finally`` and clean-up path runs, as for Ctrl-C) and records every SIGINT and
SIGTERM. A library that catches the signal itself (casadi turns Ctrl-C inside a solve into
a failed solve) leaves the record behind: :func:`check` raises it again after the call.
"""

from __future__ import annotations

import signal
from types import FrameType

from mavtool.errors import Terminated

_received: list[int] = []


def _handler(signum: int, frame: FrameType | None) -> None:
    _received.append(signum)
    if signum == signal.SIGTERM:
        raise Terminated()
    raise KeyboardInterrupt()


def install() -> None:
    """Handle SIGINT and SIGTERM in the main thread of the command-line program."""
    signal.signal(signal.SIGINT, _handler)
    signal.signal(signal.SIGTERM, _handler)


def pending() -> int | None:
    """The signal that arrived since the last :func:`clear`, if any."""
    return _received[-1] if _received else None


def check() -> None:
    """Raise the interruption that arrived while a library held it (KeyboardInterrupt or Terminated)."""
    if not _received:
        return
    signum = _received[-1]
    if signum == signal.SIGTERM:
        raise Terminated()
    raise KeyboardInterrupt()


def clear() -> None:
    _received.clear()
