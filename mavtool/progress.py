"""Progress bars for long work, on standard error."""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

import click

T = TypeVar("T")


def progress(items: Iterable[T], length: int | None = None, label: str = "", enabled: bool = True) -> Iterator[T]:
    """Yield ``items`` while drawing a progress bar on stderr (click hides it when stderr is no terminal)."""
    if not enabled:
        yield from items
        return
    make: Any = click.progressbar
    with make(items, length=length, label=label, file=sys.stderr) as bar:
        yield from bar
