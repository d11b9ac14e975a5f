"""Notes and warnings of the commands on stderr: one ``mavtool: <kind>: <text>`` line each."""

from __future__ import annotations

from collections.abc import Iterable

import click


def say(kind: str, text: str) -> None:
    """The one way notes and warnings reach stderr: ``mavtool: <kind>: <text>`` on one line."""
    click.echo(f"mavtool: {kind}: {' '.join(str(text).split())}", err=True)


def echo_warnings(items: Iterable[str]) -> None:
    """Each of ``items`` as a ``mavtool: warning: ...`` line."""
    for text in items:
        say("warning", text)
