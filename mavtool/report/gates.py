"""Gates of a batch report: ``EVALUATION.ESTIMATOR.DATASET.METRIC[:STAT] OP NUMBER`` (docs/methods.md §21).

``vio-eval.S-MSCKF.V1_02.ate.trans.rmse > 0.3`` fails (the run exits 1) when the mean over the
trials of S-MSCKF on V1_02 of ``ate.trans.rmse`` is above 0.3. A gate states the failing
condition, as ``--fail-if`` says. OP is one of ``> >= < <= == !=``. The names of the estimator and
the dataset may hold '-' and '_' but not '.'; METRIC is a dotted path into the task's result. For
an evaluation without estimators (allan, detect, calib-mocap, sysid, plan-replay) the form is
``EVALUATION.DATASET.METRIC``. The value gated is the aggregate's mean unless a suffix names
another statistic: ``:mean``, ``:std``, ``:median``, ``:min``, ``:max``, ``:n`` (``...rmse:max > 0.5``:
no trial above 0.5). A name no aggregate has is a usage error naming it and the closest names; a
group whose every task failed fails its gates (there is no value to pass them).
"""

from __future__ import annotations

import difflib
import math
import operator
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from mavtool.errors import UsageError
from mavtool.report.aggregate import STATS

OPS: dict[str, Callable[[float, float], bool]] = {
    ">": operator.gt, ">=": operator.ge, "<": operator.lt, "<=": operator.le, "==": operator.eq, "!=": operator.ne,
}
_GATE = re.compile(r"^\s*(?P<name>[^\s<>=!]+)\s*(?P<op>>=|<=|==|!=|>|<)\s*(?P<num>\S+)\s*$")


@dataclass(frozen=True)
class Gate:
    """A parsed gate: ``name`` (dotted, without the statistic), ``stat``, ``op``, ``threshold``."""

    expr: str
    name: str
    stat: str
    op: str
    threshold: float


def parse_gate(expr: str, source: str = "--fail-if") -> Gate:
    """Parse one gate expression; UsageError (one line naming ``source``) when it is malformed."""
    m = _GATE.match(expr)
    if m is None:
        raise UsageError(f"{source} {expr!r}: expected 'EVALUATION.ESTIMATOR.DATASET.METRIC[:STAT] OP NUMBER'"
                         f" with OP one of {' '.join(OPS)}")
    name, _, stat = m["name"].partition(":")
    stat = stat or "mean"
    if stat not in STATS:
        raise UsageError(f"{source} {expr!r}: unknown statistic {stat!r} (known: {', '.join(STATS)})")
    try:
        threshold = float(m["num"])
    except ValueError:
        raise UsageError(f"{source} {expr!r}: {m['num']!r} is not a number") from None
    if math.isnan(threshold):
        raise UsageError(f"{source} {expr!r}: the threshold is NaN")
    if name.count(".") < 2:
        raise UsageError(f"{source} {expr!r}: the name needs EVALUATION.ESTIMATOR.DATASET.METRIC"
                         " (EVALUATION.DATASET.METRIC for an evaluation without estimators)")
    return Gate(expr.strip(), name, stat, m["op"], threshold)


def full_name(evaluation: str, estimator: str | None, dataset: str, metric: str) -> str:
    """The dotted name of a metric as gates spell it."""
    return ".".join([evaluation, *([estimator] if estimator else []), dataset, metric])


def evaluate_gates(gates: Sequence[Gate], aggregates: Sequence[dict[str, Any]],
                   groups: Sequence[tuple[str, str | None, str]]) -> list[dict[str, Any]]:
    """The gate rows of the summary; ``groups`` are the (evaluation, estimator, dataset) of every task
    (ok or failed). UsageError for a name that neither an aggregate nor a group of failed tasks has."""
    by_name = {full_name(a["evaluation"], a["estimator"], a["dataset"], a["metric"]): a for a in aggregates}
    group_names = {full_name(ev, est, ds, "") for ev, est, ds in groups}
    rows = []
    for g in gates:
        agg = by_name.get(g.name)
        if agg is None:
            prefixes = [p for p in group_names if g.name.startswith(p)]
            if not prefixes or any(n.startswith(p) for p in prefixes for n in by_name):
                close = difflib.get_close_matches(g.name, list(by_name), n=3, cutoff=0.6)
                hint = f"; closest: {', '.join(close)}" if close else ""
                raise UsageError(f"gate {g.expr!r}: no metric {g.name!r} in the report{hint}")
            rows.append(_row(g, None, False, f"{g.expr}: no value (every task of this estimator and dataset failed)"))
            continue
        value = agg[g.stat]
        if value is None:
            rows.append(_row(g, None, False, f"{g.expr}: {g.stat} is undefined (n = {agg['n']})"))
            continue
        fails = OPS[g.op](float(value), g.threshold)
        msg = f"{g.name}:{g.stat} = {value:.6g} {g.op} {g.threshold:g}" if fails else \
            f"{g.name}:{g.stat} = {value:.6g}, not {g.op} {g.threshold:g}"
        rows.append(_row(g, value, not fails, msg))
    return rows


def _row(g: Gate, value: Any, passed: bool, message: str) -> dict[str, Any]:
    return {"expr": g.expr, "metric": f"{g.name}:{g.stat}", "value": value, "threshold": g.threshold, "op": g.op,
            "passed": passed, "message": message}
