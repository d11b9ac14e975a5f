"""Results of planning runs as JSON-ready data and terminal tables.

JSON schema (``mavtool plan sim --json``)::

    {"scenario", "solver", "params",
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

from typing import Any

import numpy as np

from mavtool.plan.simulate import RunResult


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
        "solve_ms": {
            "median": float(np.median(ms)) if ms.size else None,
            "p75": float(np.percentile(ms, 75)) if ms.size else None,
            "p95": float(np.percentile(ms, 95)) if ms.size else None,
            "max": float(np.max(ms)) if ms.size else None,
        },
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
