"""``mavtool plan``: chance-constrained MPC in simulated scenarios (``sim``) and over logs (``replay``)."""

from __future__ import annotations

import math

import click

from mavtool.commands.messages import write_document
from mavtool.commands.options import InputPath

SCENARIO_NAMES = ("forest", "two-humans", "corridor")
#: runs of one ``plan sim``
MAX_RUNS = 1000
#: the planner's workspace is |x|, |y| <= 1e4 m (:meth:`mavtool.plan.planner.CcMpcPlanner.workspace`)
GOAL_LIMIT_M = 1e4


def parse_goal(text: str) -> tuple[float, float, float]:
    """``X,Y,Z`` (m, world frame) -> three finite numbers within the planner's workspace; BadParameter otherwise."""
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise click.BadParameter("expected three numbers X,Y,Z", param_hint="--goal")
    if not all(abs(v) <= GOAL_LIMIT_M for v in vals):
        raise click.BadParameter(f"{text}: each coordinate must be within +-{GOAL_LIMIT_M:g} m (the planner's workspace)",
                                 param_hint="--goal")
    return vals[0], vals[1], vals[2]


@click.group("plan")
def plan() -> None:
    """Chance-constrained MPC for the Bebop 2 (thesis Ch. 6, paper Sec. IV)."""


@plan.command("sim")
@click.argument("scenario", type=click.Choice(SCENARIO_NAMES))
@click.option("--runs", type=click.IntRange(1, MAX_RUNS), default=1, show_default=True,
              help="Number of runs (seeds S, S+1, ...).")
@click.option("--seed", type=click.IntRange(0, 2**63 - 1), default=0, show_default=True, help="First seed (>= 0).")
@click.option("--solver", type=click.Choice(["fatrop", "ipopt"]), default=None, help="NLP solver [default: fatrop].")
@click.option("--jit/--no-jit", default=None,
              help="Compile the MPC to machine code with gcc (about 2.5x faster solves; the first build per parameter set "
                   "takes about a minute, then it is cached in ~/.cache/mavtool).  [default: on when gcc is on PATH]")
@click.option("--perception", type=click.Choice(["truth", "depth"]), default="truth", show_default=True,
              help="Obstacle estimates: truth plus Table 5-1 noise, or detector+tracker on rendered depth.")
@click.option("--params", "params_path", type=InputPath(dir_okay=False, path_type=str),
              help="YAML with sections model / mpc / sim (missing keys keep the thesis defaults).")
@click.option("--out", "out_dir", type=click.Path(path_type=str), help="Folder for the PNG plots.")
@click.option("--json", "json_path", type=click.Path(path_type=str), help="Write all results as JSON here.")
@click.option("--mcap-out", "mcap_path", type=click.Path(path_type=str),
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
    true ellipsoid), minimum centre-to-surface separation, max speed, time, solve times,
    with --perception depth the p95 of detection + tracking per depth frame, and solver
    failures; then a summary. --out writes distance_time.png (Fig. 6a), distance_hist.png
    (Fig. 6b), solve_times.png (Fig. 6c: box plots of detection + tracking per depth frame
    and of the MPC solve, against the frame and control periods) and top_view.png.
    """
    from mavtool.io.output import Output, guard_outputs
    from mavtool.plan.jit_cache import with_jit
    from mavtool.plan.params import load_plan_params
    from mavtool.plan.run_plots import PLOT_NAMES
    from mavtool.plan.run_report import SimBatch, summary_header, summary_row, table_header, table_rows
    from mavtool.plan.simulate import check_batch_size, run_batch, scenario_params
    from mavtool.table import render_table

    guard_outputs(
        [params_path],
        [
            Output("--json", json_path),
            Output("--mcap-out", mcap_path),
            Output("--out", out_dir, kind="dir", names=PLOT_NAMES),
        ],
    )
    params = with_jit(load_plan_params(params_path), jit)
    check_batch_size(scenario, seed, runs, params, params_path)
    solver_name = solver or params.mpc.solver
    results = run_batch(scenario, list(range(seed, seed + runs)), params, solver_name,
                        keep_plans=mcap_path is not None, show_progress=True, perception=perception)
    batch = SimBatch(scenario, solver_name, perception, scenario_params(scenario, params), results)  # the parameters flown
    if json_path:
        write_document(json_path, batch.to_dict())
    if mcap_path:
        from mavtool.plan.mcap_out import write_runs_mcap

        write_runs_mcap(mcap_path, results, params.mpc.dt)
    if out_dir:
        from mavtool.plan.run_plots import write_run_plots

        write_run_plots(results, out_dir, solver_name, params.mpc.r_mav, params.mpc.dt, 1.0 / params.sim.control_rate_hz)
    click.echo(render_table(table_header(results), table_rows(results),
                            f"plan sim {scenario} ({solver_name}, perception {perception})"))
    summ = batch.summary()
    click.echo(render_table(summary_header(summ), [summary_row(summ)], "summary"))


@plan.command("replay")
@click.argument("log", type=InputPath(path_type=str))
@click.option("--goal", type=str, default=None, help="Goal X,Y,Z in the world frame (m) [default: the MAV's last position].")
@click.option("--solver", type=click.Choice(["fatrop", "ipopt"]), default=None, help="NLP solver [default: fatrop].")
@click.option("--jit/--no-jit", default=None,
              help="Compile the MPC to machine code with gcc (about 2.5x faster solves; the first build per parameter set "
                   "takes about a minute, then it is cached in ~/.cache/mavtool).  [default: on when gcc is on PATH]")
@click.option("--params", "params_path", type=InputPath(dir_okay=False, path_type=str),
              help="YAML with sections model / mpc / sim.")
@click.option("--depth-topic", default=None, help="Depth image topic (default: found by role, as by mavtool detect).")
@click.option("--pose", default=None, metavar="SPEC",
              help="Camera pose source: mocap:TOPIC (needs T_M_C), LOG:TOPIC or a trajectory file "
                   "(default: /truth/camera_pose, else the MAV's mocap topic).")
@click.option("--camera-in-marker", default=None, type=InputPath(dir_okay=False, path_type=str),
              help="YAML/JSON with the 4x4 camera pose in the pose source's frame (T_M_C; default: truth metadata).")
@click.option("--json", "json_path", type=click.Path(path_type=str), help="Write the results as JSON here.")
@click.option("--mcap-out", "mcap_path", type=click.Path(path_type=str),
              help="Write MAV poses, plans (nav_msgs/Path) and the obstacles fed to the MPC to this MCAP file.")
@click.option("--out", "out_dir", type=click.Path(path_type=str),
              help="Folder for runtimes.png (Fig. 6c: detection + tracking per frame, MPC solves).")
def replay(log: str, goal: str | None, solver: str | None, jit: bool | None, params_path: str | None,
           depth_topic: str | None, pose: str | None, camera_in_marker: str | None, json_path: str | None,
           mcap_path: str | None, out_dir: str | None) -> None:
    """Re-solve the MPC along LOG with the obstacles the detector/tracker finds in it, as in the closed loop.

    Every depth frame is detected and tracked (the log's frame rate, the tracker set up as in
    ``plan sim --perception depth``); at the control rate (sim.control_rate_hz, 15 Hz) the MPC
    is solved at the MAV state from the camera pose with the two closest tracked obstacles.
    Depth frames, camera intrinsics and camera poses are read as by ``mavtool detect``
    (--depth-topic, --pose and --camera-in-marker choose them as there); LOG must hold depth
    images (sensor_msgs/Image or CompressedImage): a log without any says so.
    Prints the steps, the runtimes of detection + tracking per frame and of the solves,
    failures and the highest predicted collision probability; --json has every step (state,
    input, cmd_vel, plan, probabilities, solve time), --mcap-out the plans as
    nav_msgs/Path, --out the runtime box plot (Fig. 6c).
    """
    import numpy as np

    from mavtool.io.output import Output, guard_outputs
    from mavtool.plan.jit_cache import with_jit
    from mavtool.plan.params import load_plan_params
    from mavtool.plan.replay import (
        REPLAY_PLOT_NAMES,
        replay_log,
        replay_to_json,
        write_replay_mcap,
        write_replay_plots,
    )
    from mavtool.progress import progress
    from mavtool.table import render_table

    goal_W = None if goal is None else np.array(parse_goal(goal))
    pose_inputs = [pose, pose.rsplit(":", 1)[0]] if pose else []  # a trajectory file, or the LOG of LOG:TOPIC
    guard_outputs(
        [log, params_path, camera_in_marker, *pose_inputs],
        [Output("--json", json_path), Output("--mcap-out", mcap_path),
         Output("--out", out_dir, kind="dir", names=REPLAY_PLOT_NAMES)],
    )
    params = with_jit(load_plan_params(params_path), jit)
    res = replay_log(log, params, goal_W, solver, progress=lambda it, n: progress(it, n, "detect"),
                     depth_topic=depth_topic, pose=pose, camera_in_marker=camera_in_marker,
                     step_progress=lambda it, n: progress(it, n, "plan replay"))
    doc = replay_to_json(res)
    if json_path:
        write_document(json_path, doc)
    if mcap_path:
        write_replay_mcap(mcap_path, res, params.mpc.dt)
    if out_dir:
        write_replay_plots(out_dir, res)
    sm = doc["summary"]

    def stats(s: dict[str, float] | None) -> str:
        return "-" if s is None else f"{s['median']:.1f}/{s['p75']:.1f}/{s['p95']:.1f}/{s['max']:.1f}"

    click.echo(render_table(
        ["steps", "with obstacles", "depth frames", "det+track med/p75/p95/max (ms)", "solve med/p75/p95/max (ms)",
         "failures", "max collision prob"],
        [[sm["steps"], sm["steps_with_obstacles"], sm["depth_frames"], stats(sm["perception_ms"]), stats(sm["solve_ms"]),
          sm["solver_failures"], sm["max_collision_prob"]]],
        f"plan replay {log} ({res.solver}, goal {', '.join(f'{v:.2f}' for v in res.goal)}; frame period "
        f"{1e3 * res.frame_period_s:.1f} ms, control period {1e3 * res.control_period_s:.1f} ms)",
    ))
