"""Progress bars for long work, on standard error."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import TypeVar

import click

T = TypeVar("T")


def progress(items: Iterable[T], length: int | None = None, label: str = "", enabled: bool = True) -> Iterator[T]:
    """Yield ``items`` while drawing a progress bar on stderr (only on a terminal)."""
    if not enabled:
        yield from items
        return
    with click.progressbar(items, length=length, label=label, file=click.get_text_stream("stderr")) as bar:
        yield from bar
