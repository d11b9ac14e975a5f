"""``mavtool plan``: chance-constrained MPC in simulated scenarios (``sim``) and over logs (``replay``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import click

if TYPE_CHECKING:
    from mavtool.plan.params import PlanParams

SCENARIO_NAMES = ("forest", "two-humans", "corridor")


def with_jit(params: PlanParams, jit: bool | None) -> PlanParams:
    """``params`` with ``mpc.jit`` set: as asked, or (None) on when a C compiler is on PATH."""
    import dataclasses
    import shutil

    if jit is None:
        jit = shutil.which("gcc") is not None
    return dataclasses.replace(params, mpc=dataclasses.replace(params.mpc, jit=jit)) if jit != params.mpc.jit else params


@click.group("plan")
def plan() -> None:
    """Chance-constrained MPC for the Bebop 2 (thesis Ch. 6, paper Sec. IV)."""


@plan.command("sim")
@click.argument("scenario", type=click.Choice(SCENARIO_NAMES))
@click.option("--runs", type=click.IntRange(min=1), default=1, show_default=True, help="Number of runs (seeds S, S+1, ...).")
@click.option("--seed", type=int, default=0, show_default=True, help="First seed.")
@click.option("--solver", type=click.Choice(["fatrop", "ipopt"]), default=None, help="NLP solver [default: fatrop].")
@click.option("--jit/--no-jit", default=None,
              help="Compile the MPC to machine code with gcc (about 2.5x faster solves; the first build per parameter set "
                   "takes about a minute, then it is cached in ~/.cache/mavtool).  [default: on when gcc is on PATH]")
@click.option("--perception", type=click.Choice(["truth", "depth"]), default="truth", show_default=True,
              help="Obstacle estimates: truth plus Table 5-1 noise, or detector+tracker on rendered depth.")
@click.option("--params", "params_path", type=click.Path(exists=True, dir_okay=False, path_type=str),
              help="YAML with sections model / mpc / sim (missing keys keep the thesis defaults).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=str), help="Folder for the PNG plots.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=str), help="Write all results as JSON here.")
@click.option("--mcap-out", "mcap_path", type=click.Path(dir_okay=False, path_type=str),
              help="Write MAV poses, plans (nav_msgs/Path) and obstacle markers to this MCAP file.")
def sim(
    scenario: str,
    runs: int,
    seed: int,
    solver: str | None,
    jit: bool | None,
    perception: str,
    params_path: str | None,
    out_dir: str | None,
    json_path: str | None,
    mcap_path: str | None,
) -> None:
    """Fly SCENARIO (forest, two-humans, corridor) in closed loop with the CC-MPC.

    Prints one row per run: goal reached, collisions (MAV sphere r = 0.4 m intersecting a
    true ellipsoid), minimum centre-to-surface separation, max speed, time, solve times and
    solver failures; then a summary. --out writes distance_time.png (Fig. 6a),
    distance_hist.png (Fig. 6b), solve_times.png (Fig. 6c) and top_view.png.
    """
    from pathlib import Path

    from mavtool.io.output import write_json
    from mavtool.plan.params import load_plan_params, plan_params_to_dict
    from mavtool.plan.report import TABLE_HEADER, run_to_json, summary, table_rows
    from mavtool.plan.simulate import run_batch
    from mavtool.table import render_table

    params = with_jit(load_plan_params(params_path), jit)
    solver_name = solver or params.mpc.solver
    results = run_batch(
        scenario,
        list(range(seed, seed + runs)),
        params,
        solver_name,
        keep_plans=mcap_path is not None,
        show_progress=True,
        perception=perception,
    )
    summ = summary(results)
    if json_path:
        write_json(
            json_path,
            {
                "scenario": scenario,
                "solver": solver_name,
                "perception": perception,
                "params": plan_params_to_dict(params),
                "summary": summ,
                "runs": [run_to_json(r) for r in results],
            },
        )
    if mcap_path:
        from mavtool.plan.mcap_out import write_runs_mcap

        write_runs_mcap(mcap_path, results, params.mpc.dt)
    if out_dir:
        from mavtool.plan.plots import plot_distance_hist, plot_distance_time, plot_solve_times, plot_top_view

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        plot_distance_time(results, out / "distance_time.png", params.mpc.r_mav)
        plot_distance_hist(results, out / "distance_hist.png", params.mpc.r_mav)
        import numpy as np

        plot_solve_times({solver_name: np.concatenate([r.solve_ms for r in results])}, out / "solve_times.png", params.mpc.dt * 1e3)
        plot_top_view(results, out / "top_view.png")
    click.echo(render_table(TABLE_HEADER, table_rows(results), f"plan sim {scenario} ({solver_name}, perception {perception})"))
    sm = summ["solve_ms"]
    click.echo(
        render_table(
            ["runs", "goal reached", "collisions", "min sep (m)", "max speed (m/s)", "solve med/p75/p95 (ms)", "failures"],
            [[
                summ["runs"],
                f"{summ['successes']}/{summ['runs']}",
                summ["collisions"],
                round(summ["min_separation"], 3),
                round(summ["max_speed"], 2),
                f"{sm['median']:.1f}/{sm['p75']:.1f}/{sm['p95']:.1f}",
                summ["solver_failures"],
            ]],
            "summary",
        )
    )


@plan.command("replay")
@click.argument("log", type=click.Path(exists=True, path_type=str))
@click.option("--goal", type=str, default=None, help="Goal X,Y,Z in the world frame (m) [default: the MAV's last position].")
@click.option("--solver", type=click.Choice(["fatrop", "ipopt"]), default=None, help="NLP solver [default: fatrop].")
@click.option("--jit/--no-jit", default=None,
              help="Compile the MPC to machine code with gcc (about 2.5x faster solves; the first build per parameter set "
                   "takes about a minute, then it is cached in ~/.cache/mavtool).  [default: on when gcc is on PATH]")
@click.option("--params", "params_path", type=click.Path(exists=True, dir_okay=False, path_type=str),
              help="YAML with sections model / mpc / sim.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=str), help="Write the results as JSON here.")
@click.option("--mcap-out", "mcap_path", type=click.Path(dir_okay=False, path_type=str),
              help="Write MAV poses, plans (nav_msgs/Path) and the obstacles fed to the MPC to this MCAP file.")
def replay(log: str, goal: str | None, solver: str | None, jit: bool | None, params_path: str | None, json_path: str | None,
           mcap_path: str | None) -> None:
    """Re-solve the MPC at each MAV state of LOG (15 Hz) with the obstacles the detector/tracker finds in it.

    Depth frames, camera intrinsics and camera poses are read as by ``mavtool detect``.
    Prints per-step solve-time statistics, failures and the highest predicted collision
    probability; --json has every step (state, input, cmd_vel, plan, probabilities, solve
    time), --mcap-out the plans as nav_msgs/Path.
    """
    import numpy as np

    from mavtool.io.output import write_json
    from mavtool.plan.params import load_plan_params
    from mavtool.plan.replay import replay_log, replay_to_json, write_replay_mcap
    from mavtool.progress import progress
    from mavtool.table import render_table

    goal_W = None
    if goal is not None:
        try:
            goal_W = np.array([float(v) for v in goal.split(",")])
        except ValueError:
            goal_W = np.zeros(0)
        if goal_W.shape != (3,) or not np.all(np.isfinite(goal_W)):
            raise click.BadParameter("expected three numbers X,Y,Z", param_hint="--goal")
    params = with_jit(load_plan_params(params_path), jit)
    res = replay_log(log, params, goal_W, solver, progress=lambda it, n: progress(it, n, "detect"))
    doc = replay_to_json(res)
    if json_path:
        write_json(json_path, doc)
    if mcap_path:
        write_replay_mcap(mcap_path, res, params.mpc.dt)
    sm = doc["summary"]
    click.echo(render_table(
        ["steps", "with obstacles", "solve med/p75/p95/max (ms)", "failures", "max collision prob"],
        [[sm["steps"], sm["steps_with_obstacles"],
          f"{sm['solve_ms']['median']:.1f}/{sm['solve_ms']['p75']:.1f}/{sm['solve_ms']['p95']:.1f}/{sm['solve_ms']['max']:.1f}",
          sm["solver_failures"], sm["max_collision_prob"]]],
        f"plan replay {log} ({res.solver}, goal {', '.join(f'{v:.2f}' for v in res.goal)})",
    ))
