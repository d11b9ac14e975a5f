"""Writing a batch report's outputs from its summary (docs/methods.md §21).

``summary.json`` and ``junit.xml`` always; ``tables/*.csv`` and ``*.tex``, ``report.md`` and
``report.html`` (plots embedded) by their writers (:mod:`mavtool.report.tables`,
:mod:`mavtool.report.markdown`, :mod:`mavtool.report.plots`, :mod:`mavtool.report.html`), each a
pure function of the summary. A writer this mavtool does not have is skipped and named in
:attr:`Written.skipped`. Every file is written atomically.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

from mavtool.io.output import atomic_write
from mavtool.report.document import dumps
from mavtool.report.junit import render_junit


@dataclass
class Written:
    """The files written, and the outputs skipped with the reason."""

    paths: list[Path] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)


def _writer(module: str, what: str, written: Written) -> ModuleType | None:
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name != module:
            raise
        written.skipped.append(f"{what}: not written ({module} is not part of this mavtool)")
        return None


def _text(path: Path, text: str, written: Written) -> None:
    with atomic_write(path) as fh:
        fh.write(text)
    written.paths.append(path)


def write_outputs(summary: Mapping[str, Any], out_dir: Path) -> Written:
    """Write every output of the report into ``out_dir``."""
    out_dir = Path(out_dir)
    written = Written()
    _text(out_dir / "summary.json", dumps(summary), written)
    _text(out_dir / "junit.xml", render_junit(summary), written)
    tables = _writer("mavtool.report.tables", "tables/*.csv, *.tex", written)
    if tables is not None:
        written.paths.extend(tables.write_tables(summary, out_dir))
    markdown = _writer("mavtool.report.markdown", "report.md", written)
    if markdown is not None:
        _text(out_dir / "report.md", markdown.render_markdown(summary), written)
    plots = _writer("mavtool.report.plots", "report.html", written)
    html = _writer("mavtool.report.html", "report.html", written) if plots is not None else None
    if plots is not None and html is not None:
        _text(out_dir / "report.html", html.render_html(summary, plots.report_plots(summary)), written)
    return written
