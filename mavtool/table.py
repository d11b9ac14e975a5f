"""Plain-text tables for the terminal."""

from __future__ import annotations

from collections.abc import Sequence


def _printable(text: str) -> str:
    """``text`` with control characters escaped (a damaged log's topic names end up in tables)."""
    return text if text.isprintable() else "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def format_cell(value: object, digits: int = 4) -> str:
    """Numbers with ``digits`` significant digits, None as '-', everything else via str
    (control characters escaped, so that a cell stays on its line)."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if value != value:  # NaN
            return "-"
        return f"{value:.{digits}g}" if abs(value) >= 1e-3 or value == 0 else f"{value:.{digits - 1}e}"
    return _printable(str(value))


def render_table(header: Sequence[str], rows: Sequence[Sequence[object]], title: str | None = None) -> str:
    """Render rows as an aligned table; numeric columns are right-aligned."""
    cells = [[format_cell(v) for v in row] for row in rows]
    widths = [len(h) for h in header]
    for row in cells:
        for i, c in enumerate(row):
            widths[i] = max(widths[i], len(c))
    numeric = [all(isinstance(r[i], int | float) or r[i] is None for r in rows) if rows else False for i in range(len(header))]

    def fmt(row: Sequence[str]) -> str:
        return "  ".join(c.rjust(w) if numeric[i] else c.ljust(w) for i, (c, w) in enumerate(zip(row, widths, strict=True))).rstrip()

    lines = []
    if title:
        lines.append(_printable(title))
    lines.append(fmt(list(header)))
    lines.append("  ".join("-" * w for w in widths))
    lines.extend(fmt(r) for r in cells)
    return "\n".join(lines)
