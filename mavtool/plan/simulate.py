"""Closed-loop simulation of the CC-MPC on the Bebop 2 model (truth perception).

Loop at ``control_rate_hz`` (15 Hz, as on board): the planner gets
- the MAV state estimate: truth plus white noise (``est_noise_pos``, ``est_noise_vel``),
- obstacle estimates from :mod:`mavtool.plan.perception` (truth plus Table 5-1-level
  filtered noise, or the detector and tracker on rendered depth),
and returns an input held until the next solve. The true MAV is integrated with RK4 in
``substeps`` steps per control period, with white acceleration noise
(``process_noise_acc``, m/s^2/sqrt(Hz)) on the velocity. With depth perception the depth
frames come at ``depth_rate_hz`` (60 Hz) on their own clock, each detected and tracked when
the integration reaches its time (at the state of that substep: with 15 Hz control and 4
substeps the frames fall on the substeps), with the estimated pose the control step's
estimation error on the true one; the solve takes the tracks of the latest frame. The run ends when the MAV centre
is within ``goal_tol`` of the goal (success) or at the time limit.

Metrics (Fig. 6): at every substep the exact distance from the MAV centre to each true
obstacle ellipsoid surface; a collision is an episode where it drops below r_mav (the MAV
sphere intersects the ellipsoid), counted per obstacle.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from mavtool.errors import ParamError
from mavtool.geometry import FloatArray
from mavtool.plan.delay import DelayedPlant
from mavtool.plan.ellipsoid_distance import point_ellipsoid_distance
from mavtool.plan.params import PlanParams
from mavtool.plan.perception import Perception, make_perception
from mavtool.plan.planner import CcMpcPlanner
from mavtool.plan.worlds import Scenario, make_scenario

#: samples the runs of one batch may hold together (about 0.5 kB each in a JSON document)
MAX_BATCH_SAMPLES = 2_000_000


def check_batch_size(scenario: str, seed: int, runs: int, params: PlanParams, source: str | None = None) -> None:
    """ParamError when one run of ``scenario`` is too large to hold (:meth:`SimParams.check_run_size`, naming
    ``source``, the file the parameters came from) or when ``runs`` runs would hold more than
    :data:`MAX_BATCH_SAMPLES` samples (on ``runs``)."""
    sim = params.sim
    limit = make_scenario(scenario, seed).time_limit
    limit = min(limit, sim.time_limit) if sim.time_limit > 0 else limit
    try:
        sim.check_run_size(limit, "sim.time_limit", sim.time_limit)
    except ParamError as exc:
        raise exc.within(None, source) from exc
    samples = sim.run_size(limit)[1]
    if runs * samples > MAX_BATCH_SAMPLES:
        raise ParamError("runs", runs, f"{runs} runs of {samples} samples ({limit:g} s of {scenario}) are more than "
                                       f"{MAX_BATCH_SAMPLES} samples in memory; use at most {MAX_BATCH_SAMPLES // samples} runs")


@dataclass(frozen=True)
class PlanRecord:
    """One solve: time (s), planned states (N+1, 9), applied input (4,), fallback flag, probabilities."""

    t: float
    xs: FloatArray
    u: FloatArray
    fallback: bool
    collision_prob: FloatArray
    obstacle_ids: tuple[int, ...]
    solve_ms: float


@dataclass(frozen=True)
class RunResult:
    """One closed-loop run.

    Attributes:
        seed, scenario: identification.
        success: goal reached within the time limit.
        collisions: number of contact episodes (MAV sphere intersecting a true ellipsoid).
        min_separation: minimum over time and obstacles of the centre-to-surface distance (m).
        max_speed: m/s.  time_to_goal: s (NaN when not reached).
        solve_ms: (n_solves,) wall time of each solve.  solver_failures: failed solves.
        t: (n,) s; p, v: (n, 3) MAV truth; distances: (n, n_obstacles) m.
        obstacle_p: (n_obstacles, n, 3) true centres at ``t``.
        plans: the solve records (only kept when asked: they are large).
        problems: (P, w0) of each solve (only kept when asked, for benchmarks).
        perception_ms: (n_frames,) wall time of detection + tracking of each depth frame (ms;
            empty with truth perception), the first box of Fig. 6c beside ``solve_ms``.
    """

    seed: int
    scenario: Scenario
    success: bool
    collisions: int
    min_separation: float
    max_speed: float
    time_to_goal: float
    solve_ms: FloatArray
    solver_failures: int
    t: FloatArray
    p: FloatArray
    v: FloatArray
    distances: FloatArray
    obstacle_p: FloatArray
    plans: list[PlanRecord] = field(default_factory=list)
    problems: list[tuple[FloatArray, FloatArray]] = field(default_factory=list)
    perception_ms: FloatArray = field(default_factory=lambda: np.zeros(0))


def simulate_run(
    scenario: Scenario,
    planner: CcMpcPlanner,
    params: PlanParams,
    seed: int,
    keep_plans: bool = False,
    keep_problems: bool = False,
    perception: str = "truth",
) -> RunResult:
    """Fly one closed-loop run of ``scenario`` with ``planner`` (reset here).

    ``perception`` 'truth' (truth plus estimation noise) or 'depth' (rendered depth,
    detector and tracker in the loop), see :mod:`mavtool.plan.perception`.

    Raises:
        ParamError: a run of the scenario's time limit would hold more than
            :data:`~mavtool.plan.params.MAX_RUN_SOLVES` solves or
            :data:`~mavtool.plan.params.MAX_RUN_SAMPLES` samples; an unknown ``perception``.
    """
    sim, mpc = params.sim, params.mpc
    rng = np.random.default_rng([seed, 7])
    planner.reset()
    Tc = 1.0 / sim.control_rate_hz
    h = Tc / sim.substeps
    n_obs = len(scenario.obstacles)
    sensor = make_perception(perception, scenario, params, rng)
    axes = np.array([o.semi_axes for o in scenario.obstacles]).reshape(n_obs, 3)
    yaws = np.array([o.yaw for o in scenario.obstacles])
    box = (scenario.box_lo, scenario.box_hi)
    time_limit = min(scenario.time_limit, sim.time_limit) if sim.time_limit > 0 else scenario.time_limit
    sim.check_run_size(time_limit, "sim.time_limit", sim.time_limit)  # before holding the samples

    x = scenario.start.copy()
    ts: list[float] = [0.0]
    xs_true: list[FloatArray] = [x.copy()]
    solve_ms: list[float] = []
    plans: list[PlanRecord] = []
    problems: list[tuple[FloatArray, FloatArray]] = []
    t = 0.0
    reached = math.nan
    n_steps = math.ceil(time_limit / Tc)
    frames = perception != "truth"
    frame_dt = 1.0 / sim.depth_rate_hz
    n_frame = 0  # the next depth frame is at n_frame * frame_dt
    plant = DelayedPlant(params.model, h)  # the model's input delays; none: the plain RK4 loop (mavtool.plan.delay)
    for _ in range(n_steps):
        x_hat = x.copy()
        x_hat[:3] += rng.normal(0.0, sim.est_noise_pos, 3)
        x_hat[3:6] += rng.normal(0.0, sim.est_noise_vel, 3)
        err = x_hat - x
        if frames:
            n_frame = _frames_until(sensor, t, n_frame, frame_dt, x, err)
        estimates = sensor.observe(t, x, x_hat)
        step = planner.step(plant.plan_state(x_hat, t), scenario.goal, estimates, box)
        plant.send(t, step.u)
        solve_ms.append(step.result.solve_s * 1e3)
        if keep_plans:
            plans.append(PlanRecord(t, step.result.xs, step.u, step.fallback, step.collision_prob, step.obstacle_ids, solve_ms[-1]))
        if keep_problems:
            problems.append((step.P, step.w0))
        for _ in range(sim.substeps):
            x = plant.step(x, t, h)
            x[3:6] += sim.process_noise_acc * math.sqrt(h) * rng.normal(size=3)
            t += h
            ts.append(t)
            xs_true.append(x.copy())
            if frames:
                n_frame = _frames_until(sensor, t, n_frame, frame_dt, x, err)
        if np.linalg.norm(x[:3] - scenario.goal) < sim.goal_tol:
            reached = t
            break
    t_arr = np.array(ts)
    X = np.array(xs_true)
    if n_obs:
        obstacle_p = np.stack([o.state(t_arr)[0] for o in scenario.obstacles])
        dist = point_ellipsoid_distance(
            np.broadcast_to(X[None, :, :3], obstacle_p.shape), obstacle_p, axes[:, None, :], yaws[:, None]
        ).T
        contact = dist < mpc.r_mav
        collisions = int(np.sum(contact[0]) + np.sum(contact[1:] & ~contact[:-1]))
        min_sep = float(np.min(dist))
    else:
        obstacle_p = np.zeros((0, len(t_arr), 3))
        dist = np.zeros((len(t_arr), 0))
        collisions, min_sep = 0, math.inf
    return RunResult(
        seed,
        scenario,
        bool(np.isfinite(reached)),
        collisions,
        min_sep,
        float(np.max(np.linalg.norm(X[:, 3:6], axis=1))),
        reached,
        np.array(solve_ms),
        planner.n_failures,
        t_arr,
        X[:, :3].copy(),
        X[:, 3:6].copy(),
        dist,
        obstacle_p,
        plans,
        problems,
        np.array(getattr(sensor, "perception_ms", []), dtype=np.float64),
    )


def _frames_until(sensor: Perception, t: float, n_frame: int, frame_dt: float, x: FloatArray, err: FloatArray) -> int:
    """Run the depth frames due by ``t`` (s) from frame ``n_frame`` at the true state ``x`` (the
    estimate ``x + err``); returns the next frame's index. The 1e-9 s tolerance puts a frame that
    falls on a substep at that substep."""
    while n_frame * frame_dt <= t + 1e-9:
        sensor.frame(n_frame * frame_dt, x, x + err)
        n_frame += 1
    return n_frame


def scenario_params(scenario_name: str, params: PlanParams) -> PlanParams:
    """``params`` with ``mpc.v_max`` set to the scenario's cruise speed
    (:attr:`~mavtool.plan.worlds.Scenario.v_max`, the same for every seed) when it has one
    and ``sim.scenario_speed`` is on."""
    v = make_scenario(scenario_name, 0).v_max
    if v is None or not params.sim.scenario_speed:
        return params
    return dataclasses.replace(params, mpc=dataclasses.replace(params.mpc, v_max=v))


def run_batch(
    scenario_name: str,
    seeds: list[int],
    params: PlanParams,
    solver: str | None = None,
    keep_plans: bool = False,
    keep_problems: bool = False,
    show_progress: bool = False,
    perception: str = "truth",
) -> list[RunResult]:
    """``simulate_run`` for each seed of scenario ``scenario_name`` with one planner (its MPC
    speed the scenario's cruise speed, :func:`scenario_params`)."""
    from mavtool.progress import progress

    params = scenario_params(scenario_name, params)
    planner = CcMpcPlanner(params.mpc, params.model, solver)
    return [
        simulate_run(make_scenario(scenario_name, s), planner, params, s, keep_plans, keep_problems, perception)
        for s in progress(seeds, len(seeds), f"plan sim {scenario_name}", enabled=show_progress)
    ]
