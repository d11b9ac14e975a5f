"""Gates on evaluation results: thresholds the user sets on ATE and RPE (exit code 1 when failed)."""

from __future__ import annotations

import math
from collections.abc import Sequence

from mavtool.errors import GateFailed, ParamError
from mavtool.metrics.error_stats import summarize
from mavtool.metrics.trajectory_eval import EstimateResult


def check_thresholds(fail_ate: float | None = None, fail_rpe: float | None = None) -> None:
    """ParamError for a threshold (m) that is not a finite number >= 0; None = no gate."""
    for key, value in (("fail_ate", fail_ate), ("fail_rpe", fail_rpe)):
        if value is not None and not (math.isfinite(value) and value >= 0):
            raise ParamError(key, value, "must be a finite number >= 0 [m]")


def gate_failures(
    results: Sequence[EstimateResult], fail_ate: float | None = None, fail_rpe: float | None = None
) -> list[str]:
    """One line per failed gate: an estimate whose ATE RMSE (m) exceeds ``fail_ate`` or whose mean
    translational RPE (m) exceeds ``fail_rpe`` (or has no RPE pairs); empty when all pass."""
    failed = []
    for r in results:
        if fail_ate is not None:
            rmse = summarize(r.ate.trans).rmse
            if not rmse <= fail_ate:
                failed.append(f"{r.label}: ATE RMSE {rmse:.4g} m > {fail_ate:g} m")
        if fail_rpe is not None:
            mean = summarize(r.rpe.trans).mean
            if not mean <= fail_rpe:
                failed.append(f"{r.label}: no RPE pairs to gate on" if math.isnan(mean) else f"{r.label}: mean RPE {mean:.4g} m > {fail_rpe:g} m")
    return failed


def check_gates(results: Sequence[EstimateResult], fail_ate: float | None = None, fail_rpe: float | None = None) -> None:
    """GateFailed (one message, the failures joined by '; ') when any gate of :func:`gate_failures` fails."""
    failed = gate_failures(results, fail_ate, fail_rpe)
    if failed:
        raise GateFailed("; ".join(failed))
