"""Aggregates over trials against numpy on the same numbers."""

from __future__ import annotations

import numpy as np
import pytest

from mavtool.report.aggregate import MAX_LIST, aggregate, numeric_leaves
from mavtool.report.model import Outcome, Task
from mavtool.report.runner import TaskRecord


def rec(est: str, ds: str, trial: int, result: dict | None) -> TaskRecord:
    t = Task("vio-eval", ds, est, trial)
    if result is None:
        return TaskRecord(t, "failed", "boom", False, None, ())
    return TaskRecord(t, "ok", None, False, Outcome(result, {}), ())


def test_stats_equal_numpy_per_estimator_and_dataset() -> None:
    rng = np.random.default_rng(7)
    values = {("A", "V1"): rng.gamma(2.0, 0.1, 10), ("A", "V2"): rng.gamma(2.0, 0.1, 7), ("B", "V1"): rng.normal(1, 0.3, 4)}
    recs = []
    for (est, ds), xs in values.items():
        for k, x in enumerate(xs):
            recs.append(rec(est, ds, k, {"ate": {"trans": {"rmse": float(x)}}, "matched": 100 + k, "flag": True}))
    recs.append(rec("A", "V1", 99, None))  # a failed trial does not count
    rows = {(r["estimator"], r["dataset"], r["metric"]): r for r in aggregate(recs)}
    for (est, ds), xs in values.items():
        r = rows[est, ds, "ate.trans.rmse"]
        assert r["n"] == len(xs)
        assert r["mean"] == pytest.approx(np.mean(xs), rel=1e-12)
        assert r["std"] == pytest.approx(np.std(xs, ddof=1), rel=1e-12)
        assert r["median"] == pytest.approx(np.median(xs), rel=1e-12)
        assert (r["min"], r["max"]) == (np.min(xs), np.max(xs))
        assert rows[est, ds, "matched"]["mean"] == pytest.approx(100 + (len(xs) - 1) / 2)
    assert not any(m == "flag" for _, _, m in rows)  # booleans are no metrics


def test_one_trial_has_no_std_and_nulls_do_not_count() -> None:
    rows = aggregate([rec("A", "V1", 0, {"x": 2.0, "y": None}), rec("A", "V1", 1, {"x": None, "y": None})])
    (r,) = rows
    assert (r["metric"], r["n"], r["mean"], r["std"]) == ("x", 1, 2.0, None)


def test_leaves_of_short_lists_by_index_long_lists_skipped() -> None:
    doc = {"t": [1.0, 2.0, 3.0], "curve": list(range(MAX_LIST + 1)), "m": [[1, 2], [3, 4]], "s": "text"}
    assert dict(numeric_leaves(doc)) == {"t.0": 1.0, "t.1": 2.0, "t.2": 3.0, "m.0.0": 1.0, "m.0.1": 2.0,
                                         "m.1.0": 3.0, "m.1.1": 4.0}
