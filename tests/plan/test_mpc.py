"""CC-MPC: solver agreement, constraint satisfaction, fallback, a short closed loop and the CLI."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import casadi  # noqa: F401  (a hard dependency: a broken install fails here instead of skipping)
import numpy as np
import pytest
from click.testing import CliRunner

from mavtool.cli import cli
from mavtool.plan.chance import chance_margin
from mavtool.plan.obstacles import ObstacleEstimate
from mavtool.plan.params import MpcParams, PlanParams, SimParams
from mavtool.plan.planner import CcMpcPlanner, brake_command
from mavtool.plan.simulate import simulate_run
from mavtool.plan.worlds import Scenario, TrueObstacle
from mavtool.vehicle.dynamics import rollout


def _hover(z: float = 1.0) -> np.ndarray:
    x = np.zeros(9)
    x[2] = z
    return x


def _blocking_obstacle(vx: float = 0.0) -> ObstacleEstimate:
    return ObstacleEstimate(0, np.array([1.6, 0.05, 1.0]), np.array([vx, 0.0, 0.0]), np.array([0.4, 0.4, 0.9]), 0.0,
                            np.eye(3) * 0.01, np.eye(3) * 0.01)


def _moving_state() -> np.ndarray:
    x = _hover()
    x[3] = 1.2
    return x


def test_fatrop_and_ipopt_agree_and_respect_the_chance_constraint() -> None:
    goal = np.array([5.0, 0.0, 1.0])
    results = {}
    for solver in ("fatrop", "ipopt"):
        pl = CcMpcPlanner(MpcParams(), solver=solver)
        step = pl.step(_moving_state(), goal, [_blocking_obstacle()])
        assert step.result.success and not step.fallback
        results[solver] = (step, pl)
    (sf, pf), (si, _) = results["fatrop"], results["ipopt"]
    assert sf.result.cost == pytest.approx(si.result.cost, rel=1e-2)
    assert np.allclose(sf.result.xs[:, :3], si.result.xs[:, :3], atol=0.05)
    # dynamics hold along the plan
    xs_roll = rollout(sf.result.xs[0], sf.result.us, 0.06)
    assert np.allclose(xs_roll, sf.result.xs, atol=1e-5)
    # the linearised chance constraint holds at every stage (slack zero)
    data, _, _, _ = pf.build(_moving_state(), goal, [_blocking_obstacle()])
    m = chance_margin(si.result.xs[1:, :3], data.p_obs[:, 0], data.omega_half[:, 0], data.sigma_sum[:, 0], 0.03)
    assert np.all(m > -1e-3)
    assert np.max(si.result.slacks[:, 0]) < 1e-4
    # the obstacle is avoided: the plan leaves the straight line
    assert np.max(np.abs(si.result.xs[:, 1])) + np.max(np.abs(si.result.xs[:, 2] - 1.0)) > 0.2


def test_failed_solve_falls_back_to_braking() -> None:
    pl = CcMpcPlanner(dataclasses.replace(MpcParams(), max_iter=1))
    x = _moving_state()
    step = pl.step(x, np.array([5.0, 0.0, 1.0]), [_blocking_obstacle()])
    assert step.fallback and pl.n_failures == 1
    assert np.allclose(step.u, brake_command(x, MpcParams().u_max, 9.81))
    assert step.u[1] < 0  # pitch back against forward motion
    # applied in closed loop at 15 Hz the brake command brings the MAV to hover
    for _ in range(60):
        x = rollout(x, brake_command(x, MpcParams().u_max, 9.81)[None], 1 / 15)[-1]
    assert np.linalg.norm(x[3:6]) < 0.05 and abs(x[6]) < 0.02 and abs(x[7]) < 0.02


def test_brake_command_signs_lateral() -> None:
    x = _hover()
    x[8] = np.pi / 2  # heading +y; moving +y is forward, moving -x is left
    x[3] = -1.0
    u = brake_command(x, MpcParams().u_max, 9.81)
    assert u[0] > 0  # roll right (towards +x in W) to stop a leftward drift


def test_short_closed_loop_reaches_goal_without_collision() -> None:
    params = PlanParams(sim=dataclasses.replace(SimParams(), time_limit=12.0))
    obstacle = TrueObstacle(0, np.array([0.4, 0.4, 0.9]), 0.0, np.array([2.5, 0.1, 0.9]), np.array([2.5, 0.1, 0.9]))
    scen = Scenario("test", _hover(), np.array([5.0, 0.0, 1.0]), (obstacle,), np.array([-1.0, -3.0, 0.3]),
                    np.array([6.0, 3.0, 2.5]), 12.0, 0.1, 0.1)
    run = simulate_run(scen, CcMpcPlanner(params.mpc, params.model), params, seed=3)
    assert run.success and run.collisions == 0
    assert run.min_separation >= 0.4
    assert run.distances.shape == (len(run.t), 1)
    assert run.solver_failures == 0 and len(run.solve_ms) > 10


def test_cli_sim_json_schema_and_errors(tmp_path: Path) -> None:
    params = tmp_path / "p.yaml"
    params.write_text("sim:\n  time_limit: 0.7\n")
    out = tmp_path / "r.json"
    r = CliRunner().invoke(cli, ["plan", "sim", "two-humans", "--no-jit", "--runs", "2", "--seed", "4", "--params", str(params), "--json", str(out),
                                  "--out", str(tmp_path / "plots")])
    assert r.exit_code == 0, r.output
    assert "summary" in r.output and "min sep" in r.output
    data = json.loads(out.read_text())
    assert [run["seed"] for run in data["runs"]] == [4, 5]
    run = data["runs"][0]
    for key in ("seed", "success", "collisions", "min_separation", "max_speed", "solve_ms", "solver_failures", "mav", "obstacles"):
        assert key in run
    assert len(run["mav"]["t"]) == len(run["mav"]["p"]) == len(run["obstacles"][0]["p"])
    assert run["obstacles"][0]["semi_axes"] == [0.4, 0.4, 0.9]
    assert not run["success"]  # 0.7 s is not enough to cross 8 m
    assert (tmp_path / "plots" / "distance_hist.png").stat().st_size > 1000
    # usage errors: exit 2
    r = CliRunner().invoke(cli, ["plan", "sim", "forest", "--perception", "lidar"])
    assert r.exit_code == 2
    r = CliRunner().invoke(cli, ["plan", "sim", "nowhere"])
    assert r.exit_code == 2
    # bad parameters file: a usage error (exit 2) with one line naming the file and the key
    bad = tmp_path / "bad.yaml"
    bad.write_text("mpc:\n  no_such_weight: 1\n")
    r = CliRunner().invoke(cli, ["plan", "sim", "forest", "--params", str(bad)])
    assert r.exit_code == 2
    assert "bad.yaml" in r.output and "no_such_weight" in r.output


def test_depth_perception_in_the_loop_sees_the_obstacle() -> None:
    """Rendered depth -> detector -> tracker -> MPC: the obstacle ahead gets tracked and fed to the planner."""
    params = PlanParams(sim=dataclasses.replace(SimParams(), time_limit=1.0))
    obstacle = TrueObstacle(0, np.array([0.4, 0.4, 0.9]), 0.0, np.array([3.0, 0.0, 0.9]), np.array([3.0, 0.0, 0.9]))
    scen = Scenario("test", _hover(), np.array([6.0, 0.0, 1.0]), (obstacle,), np.array([-1.0, -3.0, 0.3]),
                    np.array([7.0, 3.0, 2.5]), 1.0)
    run = simulate_run(scen, CcMpcPlanner(params.mpc, params.model), params, seed=1, keep_plans=True, perception="depth")
    fed = [rec for rec in run.plans if rec.obstacle_ids[0] >= 0]
    assert len(fed) >= len(run.plans) - 4  # confirmed after min_hits frames
    assert run.collisions == 0 and run.solver_failures == 0


def test_replay_on_a_synthetic_log(tmp_path: Path) -> None:
    from mavtool.sim.generate import SynthOptions, synthesize
    from mavtool.sim.scenarios import get_scenario

    log = tmp_path / "ped.mcap"
    synthesize(get_scenario("pedestrians"), log, SynthOptions(duration_s=0.8, depth_rate_hz=15, show_progress=False))
    out = tmp_path / "replay.json"
    mc = tmp_path / "plans.mcap"
    r = CliRunner().invoke(cli, ["plan", "replay", str(log), "--no-jit", "--goal", "3,0,1.2", "--json", str(out), "--mcap-out", str(mc)])
    assert r.exit_code == 0, r.output
    doc = json.loads(out.read_text())
    steps = doc["steps"]
    assert len(steps) >= 10 and doc["summary"]["solver_failures"] == 0
    assert doc["summary"]["steps_with_obstacles"] >= len(steps) - 4
    # every plan starts at the logged MAV state and honours the input bounds
    u_max = np.array(MpcParams().u_max)
    for s in steps:
        assert np.allclose(s["plan"][0], s["state"][:3], atol=1e-6)
        assert np.all(np.abs(s["u"]) <= u_max + 1e-6)
        probs = [p for p in s["collision_prob"] if p is not None]
        assert all(p <= 0.03 + 1e-3 for p in probs)
    from mcap.reader import make_reader

    with open(mc, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    counts = {c.topic: summary.statistics.channel_message_counts[c.id] for c in summary.channels.values()}
    assert counts["/mpc/plan"] == len(steps)
    r = CliRunner().invoke(cli, ["plan", "replay", str(log), "--goal", "3,0"])
    assert r.exit_code == 2
