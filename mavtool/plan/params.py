"""Parameters of the planner: Bebop 2 model (Table A-3), MPC (Ch. 6, paper Sec. IV-V), simulation.

Every value has the thesis's default where the thesis gives one; the tuning weights the
thesis does not print are chosen here and named as such. All three dataclasses load from
one YAML file with sections ``model``, ``mpc`` and ``sim`` (:func:`load_plan_params`).

Units: metres, seconds, radians (degrees only where a name says ``_deg``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from os import PathLike
from typing import Any

from mavtool.errors import BadInput
from mavtool.params import load_yaml, params_from_mapping


@dataclass(frozen=True)
class BebopParams:
    """Bebop 2 dynamics parameters (Table A-3) and gravity.

    Attributes:
        k_vz, k_phi, k_theta: static gains of the vertical-speed, roll and pitch loops (-).
        tau_vz, tau_phi, tau_theta: their first-order time constants (s).
        a_x, a_y: linear drag coefficients in the yaw-aligned frame (1/s).
        g: gravity (m/s^2).
    """

    k_vz: float = 1.2270
    k_phi: float = 1.0181
    k_theta: float = 1.0167
    tau_vz: float = 0.3367
    tau_phi: float = 0.2386
    tau_theta: float = 0.2386
    a_x: float = 0.1840
    a_y: float = 0.2007
    g: float = 9.81


@dataclass(frozen=True)
class MpcParams:
    """The chance-constrained MPC of Eq. 7 (paper) / Eq. 6-1 (thesis).

    Thesis values: ``n_steps`` 25, ``dt`` 60 ms (1.5 s horizon), ``r_mav`` 0.4 m, two closest
    obstacles, ``delta`` 0.03, FOV from the D435i intrinsics (Table A-2) with the 5 m range. Input limits as in the public
    CC-MPC code (SPEC §6): tilt 12 deg, |vz| 1 m/s, yaw rate 90 deg/s; slack weight 1e4.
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

    ``obstacle_cov_growth``: 'spec' predicts obstacle covariances with SPEC §5's recurrence
    Sigma_{k+1} = Sigma_k + Sigma_v dt^2; 'exact' with (k dt)^2 Sigma_v.
    ``jit``: compile the NLP functions to machine code (gcc, cached on disk; ~2.5x faster
    solves, the first build of a parameter set takes tens of seconds).
    ``w_process_*`` (m^2 per step) and ``sigma0_pos`` (m) are the EKF process noise W and
    the initial MAV position std of Eq. 17.
    """

    n_steps: int = 25
    dt: float = 0.06
    r_mav: float = 0.4
    n_obstacles: int = 2
    delta: float = 0.03
    max_tilt_deg: float = 12.0
    max_vz: float = 1.0
    max_yaw_rate_deg: float = 90.0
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
    w_slack_fov: float = 1.0e2
    fov_constraint: bool = True
    fov_range: float = 5.0
    fov_margin: float = 0.3
    z_min: float = 0.3
    z_max: float = 2.5
    solver: str = "fatrop"
    tol: float = 1e-4
    max_iter: int = 100
    mu_init: float = 0.1
    jit: bool = False
    w_process_pos: float = 1e-4
    w_process_vel: float = 1e-3
    sigma0_pos: float = 0.05
    obstacle_cov_growth: str = "spec"

    @property
    def u_max(self) -> tuple[float, float, float, float]:
        """Input bounds (phi_d, theta_d [rad], vz_d [m/s], wz_d [rad/s])."""
        tilt = math.radians(self.max_tilt_deg)
        return (tilt, tilt, self.max_vz, math.radians(self.max_yaw_rate_deg))

    @property
    def chance_gain(self) -> float:
        """erfinv(1 - 2 delta) * sqrt(2) = Phi^-1(1 - delta): the tightening per unit std."""
        from statistics import NormalDist

        return NormalDist().inv_cdf(1.0 - self.delta)


@dataclass(frozen=True)
class SimParams:
    """Closed-loop simulation: rates, noise, obstacle-estimate errors, run limits.

    The obstacle estimate (truth perception) is truth plus an Ornstein-Uhlenbeck error with
    time constant ``obs_noise_tau`` whose stationary per-axis std gives the Table 5-1 mean
    error norms: position ``obs_pos_err`` 0.26 m, velocity ``obs_vel_err`` 0.43 m/s
    (mean of a 3-D isotropic Gaussian norm = sigma sqrt(8/pi)). The planner is told
    Sigma_o = diag(sigma_p^2) and Sigma_v = diag(min(sigma_v, sigma_v_max)^2) (Eq. 5-19 bound).

    ``time_limit`` (s) caps a run; 0 uses the scenario's own limit. A run succeeds when the
    MAV centre comes within ``goal_tol`` (m) of the goal. ``sense_range`` (m): obstacles
    whose surface is farther are not reported to the planner (truth perception).
    ``depth_max_coast`` (s): how long the tracker keeps an unseen track (depth perception).
    """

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
    time_limit: float = 0.0


@dataclass(frozen=True)
class PlanParams:
    """All planner parameters: ``model``, ``mpc`` and ``sim`` sections."""

    model: BebopParams = field(default_factory=BebopParams)
    mpc: MpcParams = field(default_factory=MpcParams)
    sim: SimParams = field(default_factory=SimParams)


def plan_params_from_dict(data: dict[str, Any], source: str | None = None) -> PlanParams:
    """Build from ``{"model": {...}, "mpc": {...}, "sim": {...}}``; unknown keys are errors."""
    if not isinstance(data, dict):
        raise BadInput(source, "parameters must be a mapping with sections model/mpc/sim")
    try:
        return params_from_mapping(PlanParams, data)
    except ValueError as exc:
        raise BadInput(source, str(exc)) from None


def load_plan_params(path: str | PathLike[str] | None) -> PlanParams:
    """Parameters from a YAML file (missing keys keep the defaults); defaults for ``None``."""
    if path is None:
        return PlanParams()
    return plan_params_from_dict(load_yaml(path) or {}, str(path))


def plan_params_to_dict(params: PlanParams) -> dict[str, Any]:
    """The parameters as plain data (for JSON output)."""
    return dataclasses.asdict(params)
