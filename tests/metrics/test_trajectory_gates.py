"""Gates on evaluation results (mavtool.metrics.trajectory_gates) against closed-form errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavtool.errors import GateFailed, ParamError
from mavtool.metrics.trajectory_eval import EvalParams, evaluate
from mavtool.metrics.trajectory_gates import check_gates, check_thresholds, gate_failures
from mavtool.trajectory import Trajectory
from tests.metrics.test_metrics import wavy

A = np.array([0.03, -0.04, 0.0])  # m/s^3: a drift growing as A s^3 (|A| = 5 cm/s^3)


def drifted(gt: Trajectory) -> Trajectory:
    """The ground truth with its positions off by A s^3, s the time since the start (same orientations)."""
    s = gt.t - gt.t[0]
    return Trajectory(gt.t, gt.p_W + (s**3)[:, None] * A, gt.q_W_X, "drift")


def test_gates_against_closed_form_errors() -> None:
    """Without alignment the ATE RMSE is |A| sqrt(mean s^6); the non-overlapping 0.5 s RPE pairs
    starting at s0 = 0, 0.5, 1, ... are off by |A| ((s0 + 0.5)^3 - s0^3) (orientations equal): gates
    just above pass, just below fail, naming both numbers."""
    gt = wavy()  # 20 Hz, 20 s
    res = evaluate(gt, drifted(gt), EvalParams(align="none"), "drift")
    s = gt.t - gt.t[0]
    ate = float(np.linalg.norm(A) * np.sqrt(np.mean(s**6)))
    s0 = s[::10][s[::10] + 0.5 <= s[-1] + 1e-9]
    rpe = float(np.linalg.norm(A) * np.mean((s0 + 0.5) ** 3 - s0**3))
    assert gate_failures([res], ate * 1.001, rpe * 1.001) == []
    check_gates([res], ate * 1.001, rpe * 1.001)
    assert gate_failures([res], fail_ate=ate * 0.999) == [f"drift: ATE RMSE {ate:.4g} m > {ate * 0.999:g} m"]
    assert gate_failures([res], fail_rpe=rpe * 0.999) == [f"drift: mean RPE {rpe:.4g} m > {rpe * 0.999:g} m"]
    with pytest.raises(GateFailed, match=r"^drift: ATE RMSE .*; drift: mean RPE "):
        check_gates([res], ate * 0.999, rpe * 0.999)
    assert gate_failures([res]) == []  # no gate set


def test_rpe_gate_without_pairs_fails() -> None:
    gt = wavy(n=40)  # 2 s: no pair 5 s apart
    res = evaluate(gt, drifted(gt), EvalParams(align="none", rpe_delta=5.0), "short")
    assert gate_failures([res], fail_rpe=1.0) == ["short: no RPE pairs to gate on"]


@pytest.mark.parametrize("value", [-1.0, math.nan, math.inf])
def test_thresholds_must_be_finite_and_non_negative(value: float) -> None:
    check_thresholds(0.0, 2.5)
    with pytest.raises(ParamError, match="fail_rpe"):
        check_thresholds(None, value)
    with pytest.raises(ParamError, match="fail_ate"):
        check_thresholds(value, None)
