"""Parameters of the planner: MPC (Ch. 6, paper Sec. IV-V), simulation, and the Bebop 2 model they fly
(:class:`mavtool.vehicle.params.BebopParams`, Table A-3).

Every value has the thesis's default where the thesis gives one; the tuning weights the
thesis does not print are chosen here and named as such. All three dataclasses load from
one YAML file with sections ``model``, ``mpc`` and ``sim`` (:func:`load_plan_params`).

Each class checks its fields where it is built (:class:`mavtool.params.Params`): type,
finite, the range in ``LIMITS`` (chosen from what the quantity means: a time constant or a
step is > 0, a weight >= 0, a probability bound in (0, 0.5)), and rules between fields
(``z_min < z_max``; the RK4 steps of the MPC and of the simulation must be stable for the
fastest loop of the model, see :func:`mavtool.vehicle.params.check_rk4_step`). A violation is a
:class:`~mavtool.errors.ParamError` (exit code 2) naming the dotted key (``mpc.dt``) and,
from a file, the file.

Units: metres, seconds, radians (degrees only where a name says ``_deg``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from os import PathLike
from typing import Any, ClassVar, Literal

from mavtool.errors import ParamError
from mavtool.params import Params, load_yaml, params_from_document
from mavtool.vehicle.params import BEBOP_LIMITS, BebopParams, InputLimits, check_rk4_step

#: samples (state + distances) one simulated run may hold: about 0.3 kB each
MAX_RUN_SAMPLES = 1_000_000
#: MPC solves one simulated run may make (a kept plan is about 2 kB)
MAX_RUN_SOLVES = 100_000

SolverName = Literal["fatrop", "ipopt"]
SOLVERS: tuple[str, ...] = ("fatrop", "ipopt")


@dataclass(frozen=True)
class MpcParams(Params):
    """The chance-constrained MPC of Eq. 7 (paper) / Eq. 6-1 (thesis).

    Thesis values: ``n_steps`` 25, ``dt`` 60 ms (1.5 s horizon), ``r_mav`` 0.4 m, two closest
    obstacles, ``delta`` 0.03, FOV from the D435i intrinsics (Table A-2) with the 5 m range. Input limits
    by default the vehicle's (:data:`mavtool.vehicle.params.BEBOP_LIMITS`); slack weight 1e4, on the
    collision and on the field-of-view / workspace constraints alike (docs/methods.md §6.2: an unseen
    region is not free space).
    The cost weights (``q_*``) and sigmoid shapes are tuning values chosen here (the thesis
    does not print them).

    Cost terms (stage k = 0..N-1, terminal N):
        goal      q_goal * ||p_N - p_g||^2 / max(||p_0 - p_g||, goal_norm_min)
                  (normalised by the current distance: a constant pull while far, quadratic near)
        input     sum_i q_u[i] * (u_i / u_max_i)^2
        collision q_obs / (1 + exp(lambda_obs * (||p_k - p_o|| - r_obs)))
        velocity  q_vel / (1 + exp(-(||v_k|| - v_max) / lambda_vel))
        yaw       q_yaw * (psi_k - psi_bar_k)^2, psi_bar_k from the previous solution
        slack     w_slack_obs * s_obs + w_slack_fov * s_fov (L1, s >= 0)

    ``obstacle_cov_growth``: 'spec' predicts obstacle covariances with docs/methods.md §5's recurrence
    Sigma_{k+1} = Sigma_k + Sigma_v dt^2; 'exact' with (k dt)^2 Sigma_v.
    ``jit``: compile the NLP functions to machine code (gcc, cached on disk; ~2.5x faster
    solves, the first build of a parameter set takes tens of seconds).
    ``look_range`` (m, 0 = off) and ``look_margin_deg``: the desired yaw turns towards the
    nearest moving obstacle (predicted speed at least ``look_speed_min``, m/s: static ones do
    not walk in) within that surface distance that is beside the field of view, to bring
    it that far inside the image edge (:meth:`mavtool.plan.planner.CcMpcPlanner.look_shift`).
    ``w_process_*`` (m^2 per step) and ``sigma0_pos`` (m) are the EKF process noise W and
    the initial MAV position std of Eq. 17.

    Ranges: ``delta`` in (0, 0.5) (at 0.5 the chance tightening is zero, beyond it loosens);
    weights >= 0 except the slack weights (> 0: a free slack makes the NLP unbounded);
    sigmoid widths, limits, ``dt``, ``tol`` and ``mu_init`` > 0; the tilt limit below 90 deg
    (tan diverges); ``n_steps`` [1, 1000], ``n_obstacles`` [1, 20] and ``max_iter``
    [1, 10000] bound the size of the NLP and of one solve.
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "n_steps": "[1, 1000]", "dt": "> 0", "r_mav": "> 0", "n_obstacles": "[1, 20]", "delta": "(0, 0.5)",
        "max_tilt_deg": "(0, 90)", "max_vz": "> 0", "max_yaw_rate_deg": "> 0",
        "q_goal": ">= 0", "goal_norm_min": "> 0", "q_u": ">= 0",
        "q_obs": ">= 0", "lambda_obs": "> 0", "r_obs": ">= 0",
        "q_vel": ">= 0", "v_max": "> 0", "lambda_vel": "> 0", "q_yaw": ">= 0",
        "w_slack_obs": "> 0", "w_slack_fov": "> 0",
        "fov_range": "> 0", "fov_margin": ">= 0", "look_range": ">= 0", "look_margin_deg": "[0, 90)", "look_speed_min": ">= 0", "z_min": "any", "z_max": "any",
        "tol": "> 0", "max_iter": "[1, 10000]", "mu_init": "> 0",
        "w_process_pos": ">= 0", "w_process_vel": ">= 0", "sigma0_pos": ">= 0",
    }

    n_steps: int = 25
    dt: float = 0.06
    r_mav: float = 0.4
    n_obstacles: int = 2
    delta: float = 0.03
    max_tilt_deg: float = BEBOP_LIMITS.max_tilt_deg
    max_vz: float = BEBOP_LIMITS.max_vz
    max_yaw_rate_deg: float = BEBOP_LIMITS.max_yaw_rate_deg
    q_goal: float = 60.0
    goal_norm_min: float = 1.0
    q_u: tuple[float, float, float, float] = (2.0, 2.0, 2.0, 1.0)
    q_obs: float = 20.0
    lambda_obs: float = 4.0
    r_obs: float = 1.3
    q_vel: float = 40.0
    v_max: float = 1.5
    lambda_vel: float = 0.08
    q_yaw: float = 4.0
    w_slack_obs: float = 1.0e4
    w_slack_fov: float = 1.0e4
    fov_constraint: bool = True
    fov_range: float = 5.0
    fov_margin: float = 0.3
    look_range: float = 3.5
    look_margin_deg: float = 10.0
    look_speed_min: float = 0.3
    z_min: float = 0.3
    z_max: float = 2.5
    solver: SolverName = "fatrop"
    tol: float = 1e-4
    max_iter: int = 100
    mu_init: float = 0.1
    jit: bool = False
    w_process_pos: float = 1e-4
    w_process_vel: float = 1e-3
    sigma0_pos: float = 0.05
    obstacle_cov_growth: Literal["spec", "exact"] = "spec"

    def check(self) -> None:
        self.require(self.z_min < self.z_max, "z_min", f"must be < z_max ({self.z_max})")

    @property
    def u_max(self) -> tuple[float, float, float, float]:
        """Input bounds (phi_d, theta_d [rad], vz_d [m/s], wz_d [rad/s])."""
        return InputLimits(self.max_tilt_deg, self.max_vz, self.max_yaw_rate_deg).u_max

    @property
    def chance_gain(self) -> float:
        """erfinv(1 - 2 delta) * sqrt(2) = Phi^-1(1 - delta): the tightening per unit std."""
        from statistics import NormalDist

        return NormalDist().inv_cdf(1.0 - self.delta)


@dataclass(frozen=True)
class SimParams(Params):
    """Closed-loop simulation: rates, noise, obstacle-estimate errors, run limits.

    The obstacle estimate (truth perception) is truth plus an Ornstein-Uhlenbeck error with
    time constant ``obs_noise_tau`` whose stationary per-axis std gives the Table 5-1 mean
    error norms: position ``obs_pos_err`` 0.26 m, velocity ``obs_vel_err`` 0.43 m/s
    (mean of a 3-D isotropic Gaussian norm = sigma sqrt(8/pi)). The planner is told
    Sigma_o = diag(sigma_p^2) and Sigma_v = diag(min(sigma_v, sigma_v_max)^2) (Eq. 5-19 bound).

    ``time_limit`` (s) caps a run; 0 uses the scenario's own limit. A run succeeds when the
    MAV centre comes within ``goal_tol`` (m) of the goal. ``sense_range`` (m): obstacles
    whose surface is farther are not reported to the planner (truth perception; ``.inf``
    reports all). ``depth_max_coast`` (s): how long the tracker keeps an unseen track
    (depth perception). ``depth_rate_hz``: depth frames per second, each detected and tracked
    (depth perception; 60 Hz, the D435i stream the thesis ran its detector on).
    ``depth_model``: the depth camera of depth perception (``mavtool.sim.depth_sensor.DepthNoise.model``:
    ``d435i``, the D435i-like model with holes, flying pixels and correlated noise, or ``ideal``).
    ``scenario_speed``: a scenario with its own cruise speed (the corridor: 2.4 m/s, the
    thesis's Scenario 2) flies with it as ``mpc.v_max``; off: ``mpc.v_max`` everywhere.

    Ranges: rates, substeps, time constants and ``goal_tol`` > 0; noise levels and errors
    >= 0; ``control_rate_hz`` up to 1 kHz, ``substeps`` up to 100 and a ``time_limit`` of at
    most a day, with at most :data:`MAX_RUN_SOLVES` solves and :data:`MAX_RUN_SAMPLES`
    samples in one run.
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "control_rate_hz": "(0, 1000]", "substeps": "[1, 100]",
        "process_noise_acc": ">= 0", "est_noise_pos": ">= 0", "est_noise_vel": ">= 0",
        "obs_pos_err": ">= 0", "obs_vel_err": ">= 0", "obs_noise_tau": "> 0", "sigma_v_max": ">= 0",
        "sense_range": "[0, inf]", "goal_tol": "> 0", "depth_max_coast": ">= 0", "depth_rate_hz": "(0, 1000]", "time_limit": "[0, 86400]",
    }

    control_rate_hz: float = 15.0
    substeps: int = 4
    process_noise_acc: float = 0.15
    est_noise_pos: float = 0.02
    est_noise_vel: float = 0.05
    obs_pos_err: float = 0.26
    obs_vel_err: float = 0.43
    obs_noise_tau: float = 0.5
    sigma_v_max: float = 0.3
    sense_range: float = 6.0
    goal_tol: float = 0.4
    depth_max_coast: float = 1.0
    depth_rate_hz: float = 60.0
    scenario_speed: bool = True
    depth_model: Literal["ideal", "d435i"] = "d435i"
    time_limit: float = 0.0

    def check(self) -> None:
        if self.time_limit > 0:
            self.check_run_size(self.time_limit, "time_limit", self.time_limit)

    def run_size(self, time_limit: float) -> tuple[int, int]:
        """Solves and samples of a run of ``time_limit`` seconds."""
        solves = math.ceil(time_limit * self.control_rate_hz)
        return solves, solves * self.substeps + 1

    def check_run_size(self, time_limit: float, key: str, value: Any) -> None:
        """ParamError on ``key`` when a run of ``time_limit`` s would be too large to hold."""
        solves, samples = self.run_size(time_limit)
        if solves > MAX_RUN_SOLVES or samples > MAX_RUN_SAMPLES:
            raise ParamError(key, value, (
                f"a {time_limit:g} s run at {self.control_rate_hz:g} Hz with {self.substeps} substeps makes "
                f"{solves} solves and {samples} samples; at most {MAX_RUN_SOLVES} and {MAX_RUN_SAMPLES}"))


@dataclass(frozen=True)
class PlanParams(Params):
    """All planner parameters: ``model``, ``mpc`` and ``sim`` sections.

    Rules between sections: the MPC step ``mpc.dt`` and the simulation step
    ``1 / (sim.control_rate_hz * sim.substeps)`` are stable RK4 steps for the model
    (:func:`mavtool.vehicle.params.check_rk4_step`).
    """

    model: BebopParams = field(default_factory=BebopParams)
    mpc: MpcParams = field(default_factory=MpcParams)
    sim: SimParams = field(default_factory=SimParams)

    def check(self) -> None:
        check_rk4_step(self.model, self.mpc.dt, "mpc.dt")
        h = 1.0 / (self.sim.control_rate_hz * self.sim.substeps)
        check_rk4_step(self.model, h, "sim.substeps", self.sim.substeps,
                       f"the simulation step 1 / (control_rate_hz substeps) = {h:.4g} s")


def plan_params_from_dict(data: Any, source: str | PathLike[str] | None = None) -> PlanParams:
    """Build from ``{"model": {...}, "mpc": {...}, "sim": {...}}`` (missing keys keep the defaults).

    Raises:
        ParamError: an unknown key or a bad value, naming the dotted key (``mpc.dt``) and ``source``.
    """
    return params_from_document(PlanParams, data, source or "", None)


def load_plan_params(path: str | PathLike[str] | None) -> PlanParams:
    """Parameters from a YAML file (missing keys keep the defaults); defaults for ``None``.

    Raises:
        BadInput: the file cannot be read or is not UTF-8 YAML.
        ParamError: a bad value, naming the file and the dotted key.
    """
    if path is None:
        return PlanParams()
    return plan_params_from_dict(load_yaml(path), path)


def plan_params_to_dict(params: PlanParams) -> dict[str, Any]:
    """The parameters as plain data (for JSON output)."""
    return dataclasses.asdict(params)
