"""Progress bars for long work, on standard error."""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

import click

T = TypeVar("T")


def progress(items: Iterable[T], length: int | None = None, label: str = "", enabled: bool = True) -> Iterator[T]:
    """Yield ``items`` while drawing a progress bar on stderr; nothing is drawn when stderr is no terminal
    (a log or a CI job: click would still print the label there, which reads as a message)."""
    if not enabled or not sys.stderr.isatty():
        yield from items
        return
    make: Any = click.progressbar
    with make(items, length=length, label=label, file=sys.stderr) as bar:
        yield from bar
