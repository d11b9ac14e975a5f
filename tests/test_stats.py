"""mavtool.stats against values worked out by hand."""

from __future__ import annotations

import math

import pytest

from mavtool.stats import summary


def test_summary_of_a_small_sample() -> None:
    s = summary([1.0, 2.0, 3.0, 4.0], ("n", "mean", "median", "rmse", "std", "p75", "p95", "max"))
    assert s == pytest.approx({
        "n": 4.0, "mean": 2.5, "median": 2.5, "rmse": math.sqrt(7.5), "std": math.sqrt(1.25),
        # linear interpolation at rank 0.75 * 3 = 2.25 and 0.95 * 3 = 2.85
        "p75": 3.25, "p95": 3.85, "max": 4.0,
    })


def test_empty_sample_and_order() -> None:
    assert list(summary([], ("max", "n", "mean"), empty=None).items()) == [("max", None), ("n", 0.0), ("mean", None)]
    assert math.isnan(summary([], ("p95",))["p95"])  # type: ignore[arg-type]


def test_unknown_name() -> None:
    with pytest.raises(KeyError, match="p99"):
        summary([1.0], ("p99",))
