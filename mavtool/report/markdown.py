"""``report.md``: the batch report as CommonMark with GitHub pipe tables, sized for a CI job
summary (docs/methods.md §21).

Sections: the title and the overall result; the protocol (mavtool version, per evaluation the
options its tasks ran with: alignment, N, RPE delta and unit, max_diff, ...; a value that
differs between tasks is shown as its range); the gates (pass / fail, one line each); the thesis
tables and, for evaluations without one, the generic table (:mod:`mavtool.report.tables`; the
CSV files hold every table at full precision); the failed tasks with their one-line errors; the
inputs with their content hashes shortened to 12 hex digits. No raw HTML: names and errors are
backslash-escaped (``| * _ ` [ ] < > # ! ~ & \\``), so a name renders as written.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

from mavtool.report.tables import Table, build_tables, display_rows, number

HASH_DIGITS = 12
#: protocol keys shown first, in words (vio-eval's: docs/methods.md §21)
PHRASES: tuple[tuple[str, str], ...] = (
    ("align", "alignment {}"), ("n_align", "over N = {} frames"), ("aligned_frames", "aligned frames {}"),
    ("rpe_delta", "RPE delta {}"), ("rpe_unit", "RPE unit {}"), ("max_diff_s", "association max_diff {} s"),
    ("t_offset_s", "t_offset {} s"),
)
_SPECIAL = re.compile(r"([\\`*_\[\]<>|#!~&{}])")


def md_escape(text: Any) -> str:
    """``text`` as literal inline Markdown on one line (CommonMark backslash escapes)."""
    return _SPECIAL.sub(r"\\\1", " ".join(str(text).split()))


def _value(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return str(v).lower() if v is not None else "none"
    if isinstance(v, float):
        return format(v, ".6g")
    if isinstance(v, Mapping):
        return ", ".join(f"{k} {_value(x)}" for k, x in sorted(v.items()))
    if isinstance(v, list | tuple):
        return ", ".join(_value(x) for x in v)
    return str(v)


def protocol_lines(summary: Mapping[str, Any]) -> list[str]:
    """One bullet per evaluation: each protocol key with its value (or its range over the tasks)."""
    proto = summary.get("protocol", {})
    lines = [f"- mavtool version: {md_escape(proto.get('mavtool_version', 'unknown'))}"]
    per_eval: dict[str, dict[str, list[Any]]] = {}
    for t in summary.get("tasks", []):
        for k, v in (t.get("protocol") or {}).items():
            per_eval.setdefault(str(t["evaluation"]), {}).setdefault(str(k), []).append(v)
    for ev, extra in sorted((proto.get("evaluations") or {}).items()):
        for k, v in (extra or {}).items():
            per_eval.setdefault(str(ev), {}).setdefault(str(k), []).append(v)
    for ev in sorted(per_eval):
        summarised = {k: _over_tasks(v) for k, v in per_eval[ev].items()}
        parts = [template.format(summarised.pop(k)) for k, template in PHRASES if k in summarised]
        parts += [f"{k} {v}" for k, v in sorted(summarised.items())]
        lines.append(f"- {md_escape(ev)}: {md_escape('; '.join(parts))}")
    return lines


def _over_tasks(values: Sequence[Any]) -> str:
    """One value, or the range (numbers) or the distinct values over the tasks."""
    distinct = sorted({_value(v) for v in values})
    nums = [x for v in values if (x := number(v)) is not None]
    if len(distinct) == 1:
        return distinct[0]
    if len(nums) == len(values):
        return f"{_value(min(nums))} to {_value(max(nums))}"
    return f"one of {' / '.join(distinct)}"


def gate_lines(gates: Sequence[Mapping[str, Any]]) -> list[str]:
    """``- PASS`` / ``- **FAIL**`` with the expression and its message (or value and threshold)."""
    out = []
    for g in gates:
        mark = "PASS" if g.get("passed") else "**FAIL**"
        detail = g.get("message") or f"value {_value(g.get('value'))}, threshold {_value(g.get('threshold'))}"
        out.append(f"- {mark}: {md_escape(g.get('expr', g.get('metric', '')))}: {md_escape(detail)}")
    return out or ["- no gates"]


def pipe_table(table: Table) -> list[str]:
    """``table`` as a GitHub pipe table (numbers right-aligned)."""
    head, rows, keys = display_rows(table, " ± ")
    lines = ["| " + " | ".join(md_escape(h) for h in head) + " |",
             "|" + "|".join(":---" if i < keys else "---:" for i in range(len(head))) + "|"]
    lines += ["| " + " | ".join(md_escape(c) for c in r) + " |" for r in rows]
    return lines


def _task_name(t: Mapping[str, Any]) -> str:
    trial = t.get("trial")
    parts = [str(t["evaluation"]), str(t.get("estimator") or "–"), str(t.get("dataset")),
             "single run" if trial is None else f"trial {trial}"]
    return " / ".join(parts)


def render_markdown(summary: Mapping[str, Any]) -> str:
    """The report as CommonMark + pipe tables (a pure function of ``summary``)."""
    tasks = list(summary.get("tasks", []))
    gates = list(summary.get("gates", []))
    failed = [t for t in tasks if t.get("status") != "ok"]
    failed_gates = [g for g in gates if not g.get("passed")]
    verdict = "**FAILED**" if failed_gates else "passed"
    out = ["# mavtool report", "",
           f"Gates {verdict} ({len(gates) - len(failed_gates)} of {len(gates)} passed); "
           f"{len(tasks) - len(failed)} of {len(tasks)} tasks ok, {len(failed)} failed, "
           f"{sum(1 for t in tasks if t.get('cached'))} from the cache.", "",
           "## Protocol", "", *protocol_lines(summary), "", "## Gates", "", *gate_lines(gates), ""]
    tables = build_tables(summary)
    with_thesis = {ev for t in tables if t.columns is not None for ev in _evaluations(summary, t)}
    shown = [t for t in tables if t.columns is not None or t.name.removesuffix("_all") not in with_thesis]
    out += ["## Results", "", "Mean ± sample std over the trials (n); every table at full precision in `tables/*.csv`.", ""]
    for t in shown:
        out += [f"### {md_escape(t.title)}", "", *pipe_table(t), ""]
    if not shown:
        out += ["No results.", ""]
    out += ["## Failed tasks", ""]
    out += [f"- {md_escape(_task_name(t))}: {md_escape(t.get('error') or 'failed')}" for t in failed] or ["- none"]
    out += ["", "## Inputs", "", "Content hashes (SHA-256, first 12 hex digits) of each task's inputs.", "",
            "| Task | Inputs |", "|:---|:---|"]
    for t in tasks:
        ins = ", ".join(f"{md_escape(role)} `{str(h)[:HASH_DIGITS]}`" for role, h in sorted((t.get("inputs") or {}).items()))
        out.append(f"| {md_escape(_task_name(t))} | {ins or '–'} |")
    return "\n".join(out) + "\n"


def _evaluations(summary: Mapping[str, Any], table: Table) -> set[str]:
    """The evaluations whose generic table a thesis table stands in for (their file-name stems)."""
    from mavtool.report.tables import THESIS_TABLES, safe_name

    return {safe_name(ev) for spec in THESIS_TABLES if spec.name == table.name for ev in spec.evaluations}


__all__ = ["md_escape", "pipe_table", "render_markdown"]
