"""Results of planning runs as JSON-ready data and terminal tables.

JSON schema (``mavtool plan sim --json``)::

    {"scenario", "solver", "perception", "params",
     "summary": {"runs", "successes", "success_rate", "collisions", "min_separation",
                 "max_speed", "solve_ms": {"median", "p75", "p95", "max"}, "solver_failures"},
     "runs": [{"seed", "success", "collisions", "min_separation", "max_speed",
               "time_to_goal", "solve_ms": [...], "solver_failures",
               "mav": {"t": [...], "p": [[x, y, z], ...]},
               "obstacles": [{"id", "semi_axes", "yaw", "t": [...], "p": [...],
                              "distance": [...]}]}]}

Obstacle positions are the true centres sampled at the MAV's times, in W, with axes
aligned with W rotated by ``yaw`` about z; ``distance`` is the exact MAV-centre to
ellipsoid-surface distance (m) at those times.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mavtool.plan.params import PlanParams, plan_params_to_dict
from mavtool.plan.simulate import RunResult
from mavtool.stats import summary as stat_summary

#: the statistics of the solve times (ms) in the summary
SOLVE_STATS = ("median", "p75", "p95", "max")


def run_to_json(run: RunResult) -> dict[str, Any]:
    """One run in the ``runs`` schema."""
    t = run.t.tolist()
    return {
        "seed": run.seed,
        "success": run.success,
        "collisions": run.collisions,
        "min_separation": run.min_separation,
        "max_speed": run.max_speed,
        "time_to_goal": run.time_to_goal,
        "solve_ms": run.solve_ms,
        "solver_failures": run.solver_failures,
        "mav": {"t": t, "p": run.p},
        "obstacles": [
            {
                "id": o.obstacle_id,
                "semi_axes": o.semi_axes,
                "yaw": o.yaw,
                "t": t,
                "p": run.obstacle_p[j],
                "distance": run.distances[:, j],
            }
            for j, o in enumerate(run.scenario.obstacles)
        ],
    }


def summary(runs: list[RunResult]) -> dict[str, Any]:
    """Aggregates over all runs."""
    ms = np.concatenate([r.solve_ms for r in runs]) if runs else np.zeros(0)
    n = len(runs)
    succ = sum(r.success for r in runs)
    return {
        "runs": n,
        "successes": succ,
        "success_rate": succ / n if n else float("nan"),
        "collisions": sum(r.collisions for r in runs),
        "min_separation": min((r.min_separation for r in runs), default=float("nan")),
        "max_speed": max((r.max_speed for r in runs), default=float("nan")),
        "solve_ms": stat_summary(ms, SOLVE_STATS, empty=None),
        "solver_failures": sum(r.solver_failures for r in runs),
        "solves": int(ms.size),
    }


def table_rows(runs: list[RunResult]) -> list[list[object]]:
    """Rows of the per-run table."""
    return [
        [
            r.seed,
            r.success,
            r.collisions,
            round(r.min_separation, 3),
            round(r.max_speed, 2),
            None if not np.isfinite(r.time_to_goal) else round(r.time_to_goal, 1),
            float(np.median(r.solve_ms)),
            float(np.percentile(r.solve_ms, 95)),
            r.solver_failures,
        ]
        for r in runs
    ]


TABLE_HEADER = ["seed", "goal", "collisions", "min sep (m)", "max speed (m/s)", "time (s)", "solve med (ms)", "solve p95 (ms)", "failures"]

#: columns of the one-row summary table (:func:`summary_row`)
SUMMARY_HEADER = ["runs", "goal reached", "collisions", "min sep (m)", "max speed (m/s)", "solve med/p75/p95 (ms)", "failures"]


def summary_row(summ: dict[str, Any]) -> list[object]:
    """The summary table's row from :func:`summary`'s aggregates."""
    sm = summ["solve_ms"]
    return [
        summ["runs"],
        f"{summ['successes']}/{summ['runs']}",
        summ["collisions"],
        round(summ["min_separation"], 3),
        round(summ["max_speed"], 2),
        f"{sm['median']:.1f}/{sm['p75']:.1f}/{sm['p95']:.1f}",
        summ["solver_failures"],
    ]


@dataclass(frozen=True)
class SimBatch:
    """The runs of one ``mavtool plan sim``: scenario name, solver, perception, parameters, runs."""

    scenario: str
    solver: str
    perception: str
    params: PlanParams
    runs: list[RunResult]

    def summary(self) -> dict[str, Any]:
        """Aggregates over all runs (:func:`summary`)."""
        return summary(self.runs)

    def to_dict(self) -> dict[str, Any]:
        """The ``--json`` document (module docstring)."""
        return {
            "scenario": self.scenario,
            "solver": self.solver,
            "perception": self.perception,
            "params": plan_params_to_dict(self.params),
            "summary": self.summary(),
            "runs": [run_to_json(r) for r in self.runs],
        }

