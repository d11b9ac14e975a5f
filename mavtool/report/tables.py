"""The report's tables: thesis layouts (Tables 4-1 to 4-3, 5-1, A-3) and one generic table per
evaluation, as CSV and LaTeX, built from ``summary["aggregates"]`` (docs/methods.md §21).

A thesis table has one row per estimator x dataset (Table 5-1: x obstacle) and one column per
metric; a cell is the mean +- the std over the trials, with ``n`` (the trials) in the last
column (in the cell instead when the row's metrics have different n). The generic table of an
evaluation lists every aggregated metric with mean, std, median, min, max and n.

LaTeX (``tables/<name>.tex``): a ``tabular`` with booktabs rules (``\\usepackage{booktabs}``),
names escaped (``\\ & % $ # _ { } ~ ^``), numbers with the fixed decimals of their column
(:attr:`Column.digits`: the thesis's own, 5 for the VIO errors, 2 for CPU % and obstacle errors,
1 for milliseconds, 4 for the identified parameters; 6 significant digits in the generic tables).
CSV (``tables/<name>.csv``): a header and one row per estimator x dataset (x obstacle) x metric
with mean, std, median, min, max, n at full precision (``repr`` of the float; empty: none);
``tables/<evaluation>_trials.csv``: every trial's value of each aggregated metric, and the
failed trials with their one-line errors.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

STATS: tuple[str, ...] = ("mean", "std", "median", "min", "max", "n")
GENERIC_FORMAT = ".6g"


@dataclass(frozen=True)
class Column:
    """One metric column: ``metric`` a dotted path into a task's result, matched at its end
    (``*`` one path segment, the obstacle of Table 5-1); ``digits`` decimals in LaTeX and Markdown."""

    label: str
    metric: str
    unit: str = ""
    digits: int = 5

    def pattern(self) -> re.Pattern[str]:
        body = r"\.".join("(?P<obj>[^.]+)" if part == "*" else re.escape(part) for part in self.metric.split("."))
        return re.compile(rf"(?:^|.*\.){body}$")

    def heading(self) -> str:
        return f"{self.label} ({self.unit})" if self.unit else self.label


@dataclass(frozen=True)
class TableSpec:
    """A thesis table: its file name, title, the evaluations it reads and its columns."""

    name: str
    title: str
    evaluations: tuple[str, ...]
    columns: tuple[Column, ...]


#: the thesis's tables; columns the summary has no aggregate for are left out, a table without any is not written
THESIS_TABLES: tuple[TableSpec, ...] = (
    TableSpec("table_4_1_scale_error", "Table 4-1: scale error (Eq. 4-4)", ("vio-eval",), (
        Column("Scale error variance", "scale_error.variance"),
        Column("Scale error mean", "scale_error.mean"),
    )),
    TableSpec("table_4_2_accuracy", "Table 4-2: RPE (Eq. 4-5) and ATE (Eq. 4-6)", ("vio-eval",), (
        Column("Translational RPE", "rpe.trans.mean", "m"),
        Column("Rotational RPE", "rpe.rot_deg.mean", "deg"),
        Column("ATE RMSE", "ate.trans.rmse", "m"),
        Column("ATE rot RMSE", "ate.rot_deg.rmse", "deg"),
    )),
    TableSpec("table_4_3_load", "Table 4-3: computational load and processing time", ("vio",), (
        Column("CPU", "cpu_percent", "%", 2),
        Column("Processing time", "runtime_ms.median", "ms", 1),
        Column("Processing time p95", "runtime_ms.p95", "ms", 1),
    )),
    TableSpec("table_5_1_tracking", "Table 5-1: obstacle estimation errors", ("detect",), (
        Column("Average position error", "tracking.*.position_error", "m", 2),
        Column("Average velocity error", "tracking.*.velocity_error", "m/s", 2),
    )),
    TableSpec("table_a_3_sysid", "Table A-3: identified parameters of the dynamic model", ("sysid",), tuple(
        Column(label, f"params.{name}", "", 4) for name, label in (
            ("K_vz", "K_vz"), ("K_phi", "K_phi"), ("K_theta", "K_theta"), ("tau_vz", "tau_vz"),
            ("tau_phi", "tau_phi"), ("tau_theta", "tau_theta"), ("A_x", "A_x"), ("A_y", "A_y"))
    )),
)


@dataclass(frozen=True)
class Table:
    """A table ready to render: ``keys`` the row-key headings, ``columns`` the metric columns (thesis
    tables) or None (generic: one metric per row, the STATS as columns); ``rows`` pairs of key values
    and, per column, the aggregate (a summary["aggregates"] entry) or None."""

    name: str
    title: str
    keys: tuple[str, ...]
    columns: tuple[Column, ...] | None
    rows: tuple[tuple[tuple[str, ...], tuple[Mapping[str, Any] | None, ...]], ...]


def _label(v: Any) -> str:
    return "" if v is None else str(v)


def thesis_table(spec: TableSpec, aggregates: Sequence[Mapping[str, Any]]) -> Table | None:
    """``spec`` filled from ``aggregates`` (None when none of its columns has data)."""
    cells: dict[tuple[str, ...], dict[int, Mapping[str, Any]]] = {}
    used: set[int] = set()
    with_obj = any("*" in c.metric for c in spec.columns)
    for a in aggregates:
        if a["evaluation"] not in spec.evaluations:
            continue
        for i, col in enumerate(spec.columns):
            m = col.pattern().match(str(a["metric"]))
            if m:
                key = (_label(a["estimator"]), _label(a["dataset"]), *((m.group("obj"),) if with_obj else ()))
                cells.setdefault(key, {})[i] = a
                used.add(i)
                break
    if not used:
        return None
    keep = sorted(used)
    rows = tuple((k, tuple(cells[k].get(i) for i in keep)) for k in sorted(cells))
    keys = ("Estimator", "Dataset", *(("Obstacle",) if with_obj else ()))
    return Table(spec.name, spec.title, keys, tuple(spec.columns[i] for i in keep), rows)


def generic_tables(aggregates: Sequence[Mapping[str, Any]]) -> list[Table]:
    """One table per evaluation: every aggregated metric of every estimator x dataset."""
    by_eval: dict[str, list[Mapping[str, Any]]] = {}
    for a in aggregates:
        by_eval.setdefault(str(a["evaluation"]), []).append(a)
    out = []
    for ev in sorted(by_eval):
        rows = sorted(((_label(a["estimator"]), _label(a["dataset"]), str(a["metric"])), (a,)) for a in by_eval[ev])
        out.append(Table(f"{safe_name(ev)}_all", f"{ev}: every metric over the trials", ("Estimator", "Dataset", "Metric"),
                         None, tuple((k, cells) for k, cells in rows)))
    return out


def build_tables(summary: Mapping[str, Any]) -> list[Table]:
    """The thesis tables with data, then the generic table of each evaluation."""
    aggregates = list(summary.get("aggregates", []))
    tables = [t for spec in THESIS_TABLES if (t := thesis_table(spec, aggregates)) is not None]
    return tables + generic_tables(aggregates)


def safe_name(text: str) -> str:
    """A file-name stem: letters, digits, ``_`` and ``-``."""
    return re.sub(r"[^A-Za-z0-9_-]+", "_", text).strip("_") or "table"


def number(x: Any) -> float | None:
    """``x`` as a finite float, or None (missing, NaN, infinite, not a number)."""
    if isinstance(x, bool) or not isinstance(x, int | float):
        return None
    return float(x) if math.isfinite(x) else None


def fmt(x: Any, digits: int | None) -> str:
    """``x`` with ``digits`` decimals (None: 6 significant digits); an en dash for no number."""
    v = number(x)
    if v is None:
        return "–"
    return format(v, GENERIC_FORMAT) if digits is None else f"{v:.{digits}f}"


def row_n(cells: Sequence[Mapping[str, Any] | None]) -> str | None:
    """The one n of a row's cells, or None when they differ."""
    ns = {int(c["n"]) for c in cells if c is not None and number(c.get("n")) is not None}
    return str(ns.pop()) if len(ns) == 1 else None


def cell_text(a: Mapping[str, Any] | None, digits: int, pm: str, with_n: bool) -> str:
    """``mean pm std`` (just the mean for one trial), `` (n)`` appended when ``with_n``."""
    if a is None:
        return "–"
    text = fmt(a.get("mean"), digits)
    if number(a.get("std")) is not None and number(a.get("n")) not in (None, 1.0):
        text += f"{pm}{fmt(a['std'], digits)}"
    return f"{text} ({a.get('n')})" if with_n else text


def display_rows(table: Table, pm: str) -> tuple[list[str], list[list[str]], int]:
    """Header, text cells and the number of key columns of ``table`` (``pm``: the plus-minus of the
    output format); the Estimator column is left out when no row has an estimator (sysid, detect)."""
    drop = bool(table.rows) and all(k[0] == "" for k, _ in table.rows)
    keys = list(table.keys[1:] if drop else table.keys)
    rows: list[list[str]] = []
    if table.columns is None:
        head = [*keys, *STATS]
        for k, c in table.rows:
            if c[0] is not None:
                rows.append([*(k[1:] if drop else k), *(str(c[0].get("n")) if s == "n" else fmt(c[0].get(s), None) for s in STATS)])
        return head, rows, len(keys)
    head = [*keys, *(c.heading() for c in table.columns), "n"]
    for k, cells in table.rows:
        n = row_n(cells)
        rows.append([*(k[1:] if drop else k),
                     *(cell_text(a, c.digits, pm, n is None) for c, a in zip(table.columns, cells, strict=True)),
                     n if n is not None else "–"])
    return head, rows, len(keys)


def full(x: Any) -> str:
    """A CSV number at full precision: ``repr`` of the float, ints as ints, empty for none."""
    if isinstance(x, bool) or x is None:
        return ""
    if isinstance(x, int):
        return str(x)
    v = number(x)
    return "" if v is None else repr(v)


def to_csv(table: Table) -> str:
    """One row per estimator x dataset (x obstacle) x metric, full precision."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    keys = [k.lower() for k in table.keys if k != "Metric"]
    w.writerow([*keys, "column", "metric", "unit", *STATS])
    columns = table.columns
    for k, cells in table.rows:
        for i, a in enumerate(cells):
            if a is None:
                continue
            col = columns[i] if columns is not None else None
            key = list(k if columns is not None else k[:2])
            w.writerow([*key, col.label if col else a["metric"], a["metric"], col.unit if col else "",
                        *(full(a.get(s)) for s in STATS)])
    return buf.getvalue()


_TEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
        "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "–": "--"}


def tex_escape(text: str) -> str:
    """``text`` for LaTeX's text mode."""
    return "".join(_TEX.get(ch, ch) for ch in str(text))


def to_tex(table: Table) -> str:
    """A booktabs ``tabular`` (a comment line with the title above it)."""
    head, rows, keys = display_rows(table, " $\\pm$ ")
    spec = "l" * keys + "r" * (len(head) - keys)
    lines = [f"% {table.title} (mavtool report; mean $\\pm$ std over n trials)",
             f"\\begin{{tabular}}{{{spec}}}", "\\toprule",
             " & ".join(tex_escape(h) for h in head) + r" \\", "\\midrule"]
    for r in rows:
        cells = [tex_escape(c) for c in r[:keys]] + [c.replace("–", "--") for c in r[keys:]]
        lines.append(" & ".join(cells) + r" \\")
    lines += ["\\bottomrule", "\\end{tabular}", ""]
    return "\n".join(lines)


def leaf(result: Any, metric: str) -> Any:
    """The value at the dotted path ``metric`` of a task's result (list items by index), or None."""
    node = result
    for part in metric.split("."):
        if isinstance(node, Mapping) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            return None
    return node


def trials_csv(summary: Mapping[str, Any], evaluation: str) -> str:
    """Every task of ``evaluation``: one row per trial x aggregated metric (value at full precision),
    and one row per failed trial with its error."""
    metrics = sorted({str(a["metric"]) for a in summary.get("aggregates", []) if a["evaluation"] == evaluation})
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["estimator", "dataset", "trial", "status", "metric", "value", "error"])
    for t in summary.get("tasks", []):
        if t["evaluation"] != evaluation:
            continue
        key = [_label(t.get("estimator")), _label(t.get("dataset")), _label(t.get("trial")), t.get("status", "")]
        if t.get("status") != "ok":
            w.writerow([*key, "", "", " ".join(str(t.get("error") or "").split())])
            continue
        for m in metrics:
            w.writerow([*key, m, full(leaf(t.get("result"), m)), ""])
    return buf.getvalue()


def write_tables(summary: Mapping[str, Any], out_dir: Path) -> list[Path]:
    """``out_dir/tables/<name>.csv`` and ``.tex`` of every table, and ``<evaluation>_trials.csv`` of
    every evaluation with tasks (atomic writes); the paths written, in that order."""
    from mavtool.io.output import atomic_write, make_dirs

    folder = make_dirs(Path(out_dir) / "tables")
    files = [(f"{t.name}.{ext}", text) for t in build_tables(summary) for ext, text in (("csv", to_csv(t)), ("tex", to_tex(t)))]
    evaluations = sorted({str(t["evaluation"]) for t in summary.get("tasks", [])})
    files += [(f"{safe_name(ev)}_trials.csv", trials_csv(summary, ev)) for ev in evaluations]
    paths: list[Path] = []
    for name, text in files:
        path = folder / name
        with atomic_write(path, "wb") as fh:  # UTF-8 whatever the locale
            fh.write(text.encode("utf-8"))
        paths.append(path)
    return paths


__all__ = ["THESIS_TABLES", "Column", "Table", "TableSpec", "build_tables", "display_rows", "leaf", "tex_escape",
           "to_csv", "to_tex", "trials_csv", "write_tables"]
