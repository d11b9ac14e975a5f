"""The summary document of a batch report (``summary.json``, ``--json``; docs/methods.md §21).

    {"protocol": {"mavtool_version": str,
                  "evaluations": {name: {key: value shared by every ok task of it}}},
     "tasks": [{"evaluation", "estimator", "dataset", "trial", "status": "ok" | "failed", "error",
                "cached", "result", "protocol", "inputs": {role: sha256 of the content}}],
     "aggregates": [{"evaluation", "estimator", "dataset", "metric", "mean", "std", "median",
                     "min", "max", "n"}],
     "gates": [{"expr", "metric", "value", "threshold", "op", "passed", "message"}]}

Tasks are sorted by (evaluation, estimator, dataset, trial), aggregates by (evaluation,
estimator, dataset, metric), gates as given; keys sorted when written. No timings, no absolute
paths: two runs on the same inputs give the same bytes (``cached`` says which outcomes the cache
gave, so compare runs with the same cache state).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from mavtool import __version__
from mavtool.report.aggregate import aggregate, group_key
from mavtool.report.document import normalised
from mavtool.report.gates import Gate, evaluate_gates
from mavtool.report.runner import TaskRecord


def task_row(r: TaskRecord) -> dict[str, Any]:
    t = r.task
    return {
        "evaluation": t.evaluation, "estimator": t.estimator, "dataset": t.dataset, "trial": t.trial,
        "status": r.status, "error": r.error, "cached": r.cached,
        "result": r.outcome.result if r.outcome is not None else None,
        "protocol": r.outcome.protocol if r.outcome is not None else None,
        "inputs": dict(r.input_hashes),
    }


def shared_protocol(records: Sequence[TaskRecord]) -> dict[str, dict[str, Any]]:
    """Per evaluation, the protocol entries every ok task of it has with the same value."""
    out: dict[str, dict[str, Any]] = {}
    for name in sorted({r.task.evaluation for r in records}):
        protos = [r.outcome.protocol for r in records if r.task.evaluation == name and r.outcome is not None]
        if not protos:
            out[name] = {}
            continue
        first = protos[0]
        out[name] = {k: v for k, v in sorted(first.items()) if all(k in p and p[k] == v for p in protos[1:])}
    return out


def build_summary(records: Sequence[TaskRecord], gates: Sequence[Gate] = ()) -> dict[str, Any]:
    """The summary of ``records`` (in task order) with ``gates`` evaluated; UsageError for a gate
    naming no metric of the report."""
    aggregates = aggregate(records)
    doc = {
        "protocol": {"mavtool_version": __version__, "evaluations": shared_protocol(records)},
        "tasks": [task_row(r) for r in records],
        "aggregates": aggregates,
        "gates": evaluate_gates(gates, aggregates, [group_key(r) for r in records]),
    }
    normal: dict[str, Any] = normalised(doc)
    return normal
