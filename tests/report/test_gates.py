"""Gates: parsing, the statistic suffix, unknown names, and their outcome."""

from __future__ import annotations

import pytest

from mavtool.errors import UsageError
from mavtool.report.gates import evaluate_gates, parse_gate

AGG = [
    {"evaluation": "vio-eval", "estimator": "S-MSCKF", "dataset": "V1_02", "metric": "ate.trans.rmse",
     "mean": 0.25, "std": 0.05, "median": 0.24, "min": 0.2, "max": 0.35, "n": 10},
    {"evaluation": "allan", "estimator": None, "dataset": "still", "metric": "kalibr.gyro_noise_density",
     "mean": 1e-4, "std": None, "median": 1e-4, "min": 1e-4, "max": 1e-4, "n": 1},
]
GROUPS = [("vio-eval", "S-MSCKF", "V1_02"), ("allan", None, "still"), ("vio-eval", "rovio", "V1_02")]


@pytest.mark.parametrize(("expr", "passed"), [
    ("vio-eval.S-MSCKF.V1_02.ate.trans.rmse > 0.3", True),
    ("vio-eval.S-MSCKF.V1_02.ate.trans.rmse > 0.2", False),
    ("vio-eval.S-MSCKF.V1_02.ate.trans.rmse >= 0.25", False),
    ("vio-eval.S-MSCKF.V1_02.ate.trans.rmse < 0.25", True),
    ("vio-eval.S-MSCKF.V1_02.ate.trans.rmse <= 0.25", False),
    ("vio-eval.S-MSCKF.V1_02.ate.trans.rmse == 0.25", False),
    ("vio-eval.S-MSCKF.V1_02.ate.trans.rmse != 0.25", True),
    ("vio-eval.S-MSCKF.V1_02.ate.trans.rmse:max > 0.3", False),
    ("vio-eval.S-MSCKF.V1_02.ate.trans.rmse:n<10", True),
    ("allan.still.kalibr.gyro_noise_density > 2e-4", True),
])
def test_gate_states_the_failing_condition(expr: str, passed: bool) -> None:
    (row,) = evaluate_gates([parse_gate(expr)], AGG, GROUPS)
    assert row["passed"] is passed
    assert row["expr"] == expr.strip() and row["message"]


def test_row_fields() -> None:
    (row,) = evaluate_gates([parse_gate("vio-eval.S-MSCKF.V1_02.ate.trans.rmse:max > 0.3")], AGG, GROUPS)
    assert row == {"expr": "vio-eval.S-MSCKF.V1_02.ate.trans.rmse:max > 0.3", "metric":
                   "vio-eval.S-MSCKF.V1_02.ate.trans.rmse:max", "value": 0.35, "threshold": 0.3, "op": ">",
                   "passed": False, "message": "vio-eval.S-MSCKF.V1_02.ate.trans.rmse:max = 0.35 > 0.3"}


@pytest.mark.parametrize("expr", ["vio-eval.S-MSCKF.V1_02.ate.trans.rmse", "a.b.c.d >> 1", "x.y.z.m > one",
                                  "vio-eval.S.V.m:p95 > 1", "vio-eval.rmse > 1", "a.b.c.d > nan"])
def test_malformed_gates_are_usage_errors(expr: str) -> None:
    with pytest.raises(UsageError, match="--fail-if"):
        parse_gate(expr)


def test_unknown_metric_names_it_and_the_closest() -> None:
    with pytest.raises(UsageError, match=r"no metric 'vio-eval.S-MSCKF.V1_02.ate.trans.rmsee'.*closest: "
                                         r"vio-eval.S-MSCKF.V1_02.ate.trans.rmse"):
        evaluate_gates([parse_gate("vio-eval.S-MSCKF.V1_02.ate.trans.rmsee > 1")], AGG, GROUPS)


def test_gate_on_a_group_whose_tasks_all_failed_fails() -> None:
    (row,) = evaluate_gates([parse_gate("vio-eval.rovio.V1_02.ate.trans.rmse > 1")], AGG, GROUPS)
    assert row["passed"] is False and row["value"] is None and "failed" in row["message"]
