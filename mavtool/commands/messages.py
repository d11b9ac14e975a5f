"""Notes and warnings of the commands on stderr: one ``mavtool: <kind>: <text>`` line each."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import click

from mavtool.errors import spell_names


def option_of(name: str) -> str | None:
    """The option of the running command whose parameter is ``name`` (``--rpe-delta``), or None."""
    ctx = click.get_current_context(silent=True)
    for p in ctx.command.params if ctx is not None else []:
        if isinstance(p, click.Option) and p.name == name:
            return p.opts[0]
    return None


def spelt(text: str) -> str:
    """A library message with its ``{name}`` remedies spelt as the running command's options."""
    return spell_names(str(text), option_of)


def spelt_warnings(doc: Any) -> Any:
    """``doc`` (a JSON document) with every string in a ``"warnings"`` list :func:`spelt`."""
    if isinstance(doc, dict):
        return {k: [spelt(w) if isinstance(w, str) else w for w in v] if k == "warnings" and isinstance(v, list)
                else spelt_warnings(v) for k, v in doc.items()}
    if isinstance(doc, list):
        return [spelt_warnings(v) for v in doc]
    return doc


def say(kind: str, text: str) -> None:
    """The one way notes and warnings reach stderr: ``mavtool: <kind>: <text>`` on one line
    (``{name}`` remedies spelt as the command's options)."""
    click.echo(f"mavtool: {kind}: {' '.join(spelt(text).split())}", err=True)


def echo_warnings(items: Iterable[str]) -> None:
    """Each of ``items`` as a ``mavtool: warning: ...`` line."""
    for text in items:
        say("warning", text)


def write_document(path: Any, doc: Any) -> None:
    """The command's ``--json`` document, its warnings spelt as the command's options, written atomically."""
    from mavtool.io.output import write_json

    write_json(path, spelt_warnings(doc))
