"""Aggregates over trials: per (evaluation, estimator, dataset), every numeric leaf of the ok
tasks' results, by its dotted path (docs/methods.md §21).

A leaf is a number (not a boolean) at a path of dict keys and list indices joined by '.'
(``ate.trans.rmse``, ``alignment.t.0``); null values (NaN in the evaluation) do not count, nor do
lists longer than :data:`MAX_LIST` (curves and series: allan's deviations, scale ratios), which
stay in the task's result. Per
metric: ``n`` the trials that have it, ``mean``, ``median``, ``min``, ``max`` and ``std`` the
sample standard deviation (ddof = 1: the spread of a trial around the mean over trials, the
usual one for a table of "mean +- std over N trials"; null for n = 1).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from mavtool.report.runner import TaskRecord

#: longest list whose items are metrics (a vector, a small matrix)
MAX_LIST = 16
STATS = ("mean", "std", "median", "min", "max", "n")
#: ddof of the aggregates' std (sample standard deviation)
STD_DDOF = 1


def numeric_leaves(doc: Any, prefix: str = "") -> Iterator[tuple[str, float]]:
    """(dotted path, value) of every number in ``doc`` (booleans and nulls skipped)."""
    if isinstance(doc, Mapping):
        for k in sorted(doc):
            yield from numeric_leaves(doc[k], f"{prefix}{k}.")
    elif isinstance(doc, list | tuple) and len(doc) <= MAX_LIST:
        for i, v in enumerate(doc):
            yield from numeric_leaves(v, f"{prefix}{i}.")
    elif isinstance(doc, int | float) and not isinstance(doc, bool):
        yield prefix[:-1], float(doc)


def group_key(record: TaskRecord) -> tuple[str, str | None, str]:
    """(evaluation, estimator, dataset) of a task."""
    t = record.task
    return (t.evaluation, t.estimator, t.dataset)


def stats(values: Sequence[float]) -> dict[str, float | int | None]:
    """mean, std (ddof = :data:`STD_DDOF`), median, min, max and n of ``values``."""
    x = np.asarray(values, dtype=np.float64)
    n = int(x.size)
    return {
        "mean": float(np.mean(x)),
        "std": float(np.std(x, ddof=STD_DDOF)) if n > STD_DDOF else None,
        "median": float(np.median(x)),
        "min": float(np.min(x)),
        "max": float(np.max(x)),
        "n": n,
    }


def aggregate(records: Sequence[TaskRecord]) -> list[dict[str, Any]]:
    """The aggregate rows, sorted by (evaluation, estimator, dataset, metric)."""
    groups: dict[tuple[str, str | None, str], dict[str, list[float]]] = {}
    for r in records:
        if r.status != "ok" or r.outcome is None:
            continue
        metrics = groups.setdefault(group_key(r), {})
        for path, value in numeric_leaves(r.outcome.result):
            metrics.setdefault(path, []).append(value)
    rows = []
    for (ev, est, ds), metrics in sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][1] or "", kv[0][2])):
        for metric in sorted(metrics):
            rows.append({"evaluation": ev, "estimator": est, "dataset": ds, "metric": metric, **stats(metrics[metric])})
    return rows
