"""The VIO evaluation as tables (thesis Tables 4-1, 4-2, 4-4) and as the ``--json`` document."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from mavtool.metrics.error_stats import summarize
from mavtool.metrics.trajectory_eval import EstimateResult, EvalParams
from mavtool.table import render_table
from mavtool.trajectory import Trajectory


def describe(params: EvalParams) -> str:
    n = "all" if params.n_align is None else f"first {params.n_align}"
    pairs = "all pairs" if params.all_pairs else "non-overlapping"
    sync = f"nearest stamp within {params.max_diff:g} s" if params.sync == "nearest" else "interpolated ground truth"
    offset = "t_offset auto" if params.t_offset == "auto" else f"t_offset {params.t_offset:g} s"
    return (
        f"association: {sync} ({offset}); alignment: {params.align} over {n} poses; "
        f"RPE over {params.rpe_delta:g} {params.rpe_unit} ({pairs}); scale error over K = {params.scale_k}"
    )


def render_report(gt: Trajectory, results: Sequence[EstimateResult], params: EvalParams) -> str:
    """The three tables of an evaluation, as text."""
    head = f"ground truth: {gt.name} ({len(gt)} poses)\n{describe(params)}"
    ate_rows, rpe_rows, scale_rows = [], [], []
    for r in results:
        at, ar = summarize(r.ate.trans), summarize(r.ate.rot_deg)
        ate_rows.append([r.label, r.matched, at.rmse, at.mean, at.median, at.std, at.max, ar.rmse, ar.mean])
        rt, rr = summarize(r.rpe.trans), summarize(r.rpe.rot_deg)
        rpe_rows.append([r.label, rt.n, rt.mean, rt.rmse, rt.median, rt.std, rt.max, rr.mean, rr.rmse])
        scale_rows.append([r.label, r.alignment.s, r.scale.mean, r.scale.variance])
    t1 = render_table(
        ["estimate", "matched", "rmse [m]", "mean", "median", "std", "max", "rot rmse [deg]", "rot mean"], ate_rows,
        "ATE (Eq. 4-6)",
    )
    t2 = render_table(
        ["estimate", "pairs", "mean [m]", "rmse", "median", "std", "max", "rot mean [deg]", "rot rmse"], rpe_rows,
        f"RPE over {params.rpe_delta:g} {params.rpe_unit} (Eq. 4-5)",
    )
    t3 = render_table(["estimate", "align scale", "mean |s-1|", "variance"], scale_rows, f"Scale error, K = {params.scale_k} (Eq. 4-4)")
    offsets = [f"time offset {r.label}: {r.time_offset.value * 1e3:+.2f} ms +- {r.time_offset.std * 1e3:.2f} ms"
               f" (1 sigma, {r.time_offset.method}; added to its stamps)" for r in results if r.time_offset is not None]
    return "\n\n".join([head, *(["\n".join(offsets)] if offsets else []), t1, t2, t3])


def report_dict(gt_spec: str, gt: Trajectory, results: Sequence[EstimateResult], params: EvalParams) -> dict[str, Any]:
    """The ``--json`` document: ``{"ground_truth", "params", "estimates": [...]}``."""
    from dataclasses import asdict

    return {
        "ground_truth": {"source": gt_spec, "poses": len(gt)},
        "params": asdict(params),
        "estimates": [r.to_dict() for r in results],
    }
