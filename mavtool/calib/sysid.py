"""Platform identification of the Bebop 2 model (App. A-4, SPEC §2, Table A-3).

From logged velocity commands (geometry_msgs Twist / TwistStamped, bebop_autonomy
convention, converted to model inputs with the input limits ``u_max``: phi_d =
-linear.y tilt_max, theta_d = linear.x tilt_max, vz_d = linear.z vz_max, wz_d =
angular.z wz_max) and mocap poses of the body (marker frame taken as the body frame B, FLU):

1. Smoothing splines (scipy ``make_smoothing_spline``) of the positions give the velocity;
   attitude (phi, theta, psi) from ``R_W_B = Rz(psi) Rx(phi) Ry(theta)`` (the model's
   convention, :func:`mavtool.plan.model.attitude_matrix`), splined likewise. The spline's
   weight is set from a cut-off frequency: with sample spacing h the sum of squares is about
   ``(1/h) int (y - f)^2 dt``, so the smoother's response is ``1 / (1 + lam h (2 pi f)^4)`` and
   ``lam = 1 / (h (2 pi f_c)^4)`` (scipy's GCV choice is O(n^2) here).
2. First-order loops (K, tau) for vz, phi and theta: output-error least squares of the
   exact zero-order-hold response of ``tau y' = K u - y`` (simulated on a 1 ms grid with
   ``scipy.signal.lfilter``, from the measured initial value) against the measurement.
3. Drag A_x, A_y: linear least squares of the model's horizontal equation in W,
   ``Rz(psi) a_tilt - dv_W/dt = A_x e_fwd v_fwd + A_y e_left v_left`` (a_tilt from the measured
   attitude, e_fwd / e_left the yaw frame's axes), with every term passed through the same
   slower smoothing spline (``drag_cutoff_hz``) so that the twice-differentiated mocap noise
   stays small and both sides see the same filter.
4. 95 % confidence intervals from the residual variance and the Jacobian, inflated by the
   residuals' integrated autocorrelation (coloured residuals would otherwise give CIs too narrow).
5. Validation on the held-out end of the log: the full model (numpy RK4 of
   :mod:`mavtool.plan.model`) simulated from the measured state over windows of
   ``validation_horizon_s``, R^2 and RMSE of vz, phi, theta and the yaw-frame velocities.

Units: s, m, m/s, rad. Computation is separate from reading the log (:func:`read_sysid_inputs`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from mavtool.calib.numerics import check_positions
from mavtool.diagnostics import collect_numeric_warnings
from mavtool.errors import BadInput, ParamError
from mavtool.geometry import FloatArray
from mavtool.params import Params, params_from_yaml
from mavtool.plan.params import BebopParams, MpcParams
from mavtool.resources import require_memory

TABLE_NAMES = ("K_vz", "K_phi", "K_theta", "tau_vz", "tau_phi", "tau_theta", "A_x", "A_y")
FIELD = {"K_vz": "k_vz", "K_phi": "k_phi", "K_theta": "k_theta", "tau_vz": "tau_vz", "tau_phi": "tau_phi",
         "tau_theta": "tau_theta", "A_x": "a_x", "A_y": "a_y"}
"""Table A-3 names -> BebopParams field names."""

#: bounds of the time constants in the output-error fit (s): a value at a bound is not identified
TAU_BOUNDS = (1e-3, 10.0)
#: fewest pose samples of the fit part and of the held-out part
MIN_FIT_SAMPLES = 50
MIN_VALIDATION_SAMPLES = 10
#: |normalised command| above which a cmd_vel value is not a bebop_autonomy command
MAX_COMMAND = 10.0
#: step of the validation simulation (s)
VALIDATION_DT = 0.01
#: bytes per point of the zero-order-hold grid (stamps, 4 inputs, one simulated response, interpolation)
_GRID_BYTES = 64


@dataclass(frozen=True)
class SysidParams(Params):
    """Identification settings.

    ``u_max`` = (tilt rad, tilt rad, vz m/s, yaw rate rad/s) that a normalised command of 1
    means (default: the planner's input limits, MpcParams.u_max; tilts below pi/2).
    ``validation_fraction``: share of the log (at its end) held out for validation, in (0, 1);
    ``validation_horizon_s``: length of each validation window simulated from the measured
    state (s); ``grid_dt_s``: step of the zero-order-hold simulation of the first-order loops
    (s, at most 0.1 s so that the 0.2-0.3 s time constants are resolved); ``cutoff_hz``: cut-off
    of the smoothing splines of position and attitude; ``drag_cutoff_hz``: the slower cut-off of
    the drag regression (not above ``cutoff_hz``), both in [0.01, 1000] Hz;
    ``min_attitude_range_deg`` / ``min_speed_range_mps``: below both, the log has no motion;
    ``g``: gravity (m/s^2).
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "u_max": "> 0",
        "validation_fraction": "(0, 1)",
        "validation_horizon_s": "> 0",
        "grid_dt_s": "(0, 0.1]",
        "cutoff_hz": "[0.01, 1000]",
        "drag_cutoff_hz": "[0.01, 1000]",
        "min_attitude_range_deg": ">= 0",
        "min_speed_range_mps": ">= 0",
        "g": "> 0",
    }

    u_max: tuple[float, float, float, float] = MpcParams().u_max
    validation_fraction: float = 0.25
    validation_horizon_s: float = 5.0
    grid_dt_s: float = 0.001
    cutoff_hz: float = 8.0
    drag_cutoff_hz: float = 1.5
    min_attitude_range_deg: float = 1.0
    min_speed_range_mps: float = 0.05
    g: float = 9.81

    def check(self) -> None:
        self.require(self.u_max[0] < np.pi / 2 and self.u_max[1] < np.pi / 2, "u_max",
                     "the two tilt limits (rad) must be below pi/2")
        self.require(self.drag_cutoff_hz <= self.cutoff_hz, "drag_cutoff_hz",
                     f"must be <= cutoff_hz ({self.cutoff_hz:g} Hz): the drag regression is the slower smoother")

    @classmethod
    def from_yaml(cls, path: str | Path) -> SysidParams:
        """From a YAML file of these keys; BadInput for a file that is not UTF-8 YAML,
        ParamError naming the file and the key for a bad value."""
        return params_from_yaml(cls, path)


@dataclass(frozen=True)
class SysidInputs:
    """Commands (model inputs, held from their stamp on) and body poses."""

    t_cmd: FloatArray
    u: FloatArray
    """(n, 4) phi_d, theta_d, vz_d, wz_d."""
    t: FloatArray
    p_W: FloatArray
    R_W_B: FloatArray


def euler_from_matrix(R: FloatArray) -> FloatArray:
    """(n, 3) (phi, theta, psi) of ``R = Rz(psi) Rx(phi) Ry(theta)``; psi unwrapped."""
    phi = np.arcsin(np.clip(R[:, 2, 1], -1.0, 1.0))
    theta = np.arctan2(-R[:, 2, 0], R[:, 2, 2])
    psi = np.unwrap(np.arctan2(-R[:, 0, 1], R[:, 1, 1]))
    return np.stack([phi, theta, psi], axis=1)


def cmd_to_inputs(cmd: FloatArray, u_max: tuple[float, float, float, float]) -> FloatArray:
    """Normalised cmd_vel (n, 4) = (linear.x, linear.y, linear.z, angular.z) -> inputs (n, 4)."""
    return np.stack([-cmd[:, 1] * u_max[0], cmd[:, 0] * u_max[1], cmd[:, 2] * u_max[2], cmd[:, 3] * u_max[3]], axis=1)


# ----------------------------------------------------------------------------- fitting


def zoh(t_cmd: FloatArray, u: FloatArray, t: FloatArray) -> FloatArray:
    """Commands held from their stamp on, sampled at ``t`` (before the first command: 0)."""
    k = np.searchsorted(t_cmd, t, side="right") - 1
    out = np.where((k >= 0)[:, None] if u.ndim == 2 else k >= 0, u[np.clip(k, 0, None)], 0.0)
    return np.asarray(out)


def first_order_response(u: FloatArray, y0: float, K: float, tau: float, dt: float) -> FloatArray:
    """Exact ZOH response of ``tau y' = K u - y`` on a uniform grid (u[k] held over [k, k+1))."""
    from scipy.signal import lfilter

    a = np.exp(-dt / tau)
    y, _ = lfilter([0.0, (1 - a) * K], [1.0, -a], u, zi=[a * y0])
    y[0] = y0
    return np.asarray(y)


def _inflation(res: FloatArray) -> float:
    """Integrated autocorrelation 1 + 2 sum rho_k (up to the first rho_k < 0.05) of residuals, >= 1."""
    r = res - res.mean()
    n = len(r)
    if n < 10:
        return 1.0
    f = np.fft.rfft(r, 2 * n)
    ac = np.fft.irfft(f * np.conj(f))[:n]
    ac /= ac[0] if ac[0] > 0 else 1.0
    below = np.flatnonzero(ac[1:] < 0.05)
    m = int(below[0]) if below.size else n - 1
    return float(max(1.0, 1.0 + 2.0 * ac[1 : m + 1].sum()))


@dataclass(frozen=True)
class ChannelFit:
    """Estimates, their 95 % half-widths and the fit residual RMS of one channel."""

    values: FloatArray
    ci95: FloatArray
    rms: float


def fit_first_order(t_grid: FloatArray, u_grid: FloatArray, t_meas: FloatArray, y_meas: FloatArray) -> ChannelFit:
    """(K, tau) of ``tau y' = K u - y`` by output-error least squares (scipy least_squares)."""
    from scipy.optimize import least_squares

    dt = float(t_grid[1] - t_grid[0])
    y0 = float(y_meas[0])

    def resid(th: FloatArray) -> FloatArray:
        y = first_order_response(u_grid, y0, th[0], th[1], dt)
        return np.interp(t_meas, t_grid, y) - y_meas

    # start: static gain from the regression y ~ K u, tau 0.3 s
    uu = np.interp(t_meas, t_grid, u_grid)
    k0 = float(uu @ y_meas) / max(float(uu @ uu), 1e-12) or 1.0
    sol = least_squares(resid, [k0, 0.3], bounds=([-np.inf, TAU_BOUNDS[0]], [np.inf, TAU_BOUNDS[1]]), x_scale=[1.0, 0.1])
    return _with_ci(sol.x, sol.jac, sol.fun)


def _with_ci(x: FloatArray, J: FloatArray, res: FloatArray) -> ChannelFit:
    n, k = J.shape
    s2 = float(res @ res) / max(n - k, 1)
    cov = np.linalg.pinv(J.T @ J) * s2 * _inflation(res)
    return ChannelFit(np.asarray(x, dtype=np.float64), 1.959964 * np.sqrt(np.clip(np.diag(cov), 0, None)), float(np.sqrt(np.mean(res**2))))


def fit_drag(y: FloatArray, X: FloatArray) -> ChannelFit:
    """(A_x, A_y) of ``y = X (A_x, A_y)`` by linear least squares (y (m,), X (m, 2))."""
    A = np.asarray(np.linalg.lstsq(X, y, rcond=None)[0], dtype=np.float64)
    return _with_ci(A, X, y - X @ A)


@dataclass(frozen=True)
class Smoothed:
    """Spline-smoothed measurements at the mocap stamps (relative time, s)."""

    t: FloatArray
    p: FloatArray
    v: FloatArray
    a: FloatArray
    att: FloatArray
    """(n, 3) phi, theta, psi."""


def spline_lam(t: FloatArray, cutoff_hz: float) -> float:
    """Smoothing-spline weight for a cut-off frequency (module docstring)."""
    h = float(np.median(np.diff(t)))
    return 1.0 / (h * (2 * np.pi * cutoff_hz) ** 4)


def smooth(t: FloatArray, y: FloatArray, cutoff_hz: float, derivatives: int = 0) -> list[FloatArray]:
    """Values (and up to ``derivatives`` derivatives) at ``t`` of the smoothing spline of y (n,)."""
    from scipy.interpolate import make_smoothing_spline

    s = make_smoothing_spline(t, y, lam=spline_lam(t, cutoff_hz))
    return [s(t), *[s.derivative(d)(t) for d in range(1, derivatives + 1)]]


def smooth_measurements(t: FloatArray, p_W: FloatArray, R_W_B: FloatArray, cutoff_hz: float) -> Smoothed:
    """Smoothing splines of position (with 1st, 2nd derivatives) and attitude at ``cutoff_hz``."""
    att = euler_from_matrix(R_W_B)
    P, V, A, E = (np.empty_like(p_W) for _ in range(4))
    for i in range(3):
        P[:, i], V[:, i], A[:, i] = smooth(t, p_W[:, i], cutoff_hz, 2)
        E[:, i] = smooth(t, att[:, i], cutoff_hz)[0]
    return Smoothed(t, P, V, A, E)


@dataclass(frozen=True)
class SysidResult:
    """Identified parameters, CIs, validation metrics and the traces for the plots."""

    params: dict[str, float]
    ci95: dict[str, float]
    fit_rms: dict[str, float]
    validation: dict[str, dict[str, float]]
    n_fit: int
    n_val: int
    t_val: FloatArray
    measured: dict[str, FloatArray]
    predicted: dict[str, FloatArray]
    warnings: tuple[str, ...] = ()
    """One-line texts on what makes the result weak (a loop barely excited, a time constant at
    its fit bound, a validation channel without variation, repeated stamps, numerics)."""

    def bebop_params(self, g: float = 9.81) -> BebopParams:
        """The fitted values as the planner's model parameters."""
        return BebopParams(**{FIELD[k]: float(v) for k, v in self.params.items()}, g=g)

    def to_dict(self) -> dict[str, Any]:
        return {
            "params": self.params,
            "ci95": self.ci95,
            "validation": self.validation,
            "fit_rms": self.fit_rms,
            "samples": {"fit": self.n_fit, "validation": self.n_val},
            "model": dataclasses.asdict(self.bebop_params()),
            "warnings": list(self.warnings),
        }


def _fit_drag(sm: Smoothed, p_W: FloatArray, fit: np.ndarray, params: SysidParams) -> ChannelFit:
    """Drag from the horizontal equation in W, every term smoothed at ``drag_cutoff_hz``."""
    t, fc = sm.t, params.drag_cutoff_hz
    phi, theta, psi = sm.att[:, 0], sm.att[:, 1], sm.att[:, 2]
    c, s = np.cos(psi), np.sin(psi)
    a_fwd, a_left = params.g * np.tan(theta) / np.cos(phi), -params.g * np.tan(phi)
    v_Y = _yaw_frame(psi, sm.v)
    tilt_W = [c * a_fwd - s * a_left, s * a_fwd + c * a_left]
    reg_x = [c * v_Y[:, 0], s * v_Y[:, 0]]  # e_fwd v_fwd (x, y components)
    reg_y = [-s * v_Y[:, 1], c * v_Y[:, 1]]  # e_left v_left
    y, X = [], []
    for i in range(2):
        acc = smooth(t, p_W[:, i], fc, 2)[2]
        y.append(smooth(t, tilt_W[i], fc)[0][fit] - acc[fit])
        X.append(np.stack([smooth(t, reg_x[i], fc)[0][fit], smooth(t, reg_y[i], fc)[0][fit]], axis=1))
    return fit_drag(np.concatenate(y), np.concatenate(X))


def _yaw_frame(psi: FloatArray, v: FloatArray) -> FloatArray:
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]], axis=1)


def identify(inp: SysidInputs, params: SysidParams = SysidParams(), source: str | None = None, topic: str | None = None) -> SysidResult:
    """Fit the 8 parameters; validate on the last ``validation_fraction`` of the log.

    ``warnings`` of the result name what makes it weak (see :class:`SysidResult`); numpy's
    RuntimeWarnings end up there too instead of on stderr.

    Raises:
        BadInput: too few samples (in all, in the fit or the held-out part), no motion / no
            excitation in the data, or identified values the model cannot take.
        ParamError: a ``grid_dt_s`` whose simulation grid does not fit in memory.
    """
    numeric: list[str] = []
    notes: list[str] = []
    with collect_numeric_warnings(numeric, str(source)):
        res = _identify(inp, params, source, topic, notes)
    return dataclasses.replace(res, warnings=(*notes, *numeric))


def _weak_fits(values: dict[str, float], ci: dict[str, float]) -> list[str]:
    """Warnings for time constants at their fit bounds and for values whose 95 % CI exceeds them."""
    out = []
    for k in ("tau_vz", "tau_phi", "tau_theta"):
        lo, hi = TAU_BOUNDS
        if values[k] <= lo * (1 + 1e-6) or values[k] >= hi * (1 - 1e-6):
            out.append(f"{k} = {values[k]:.4g} s lies at the bound of the fit ({lo:g}-{hi:g} s): not identified")
    for k in TABLE_NAMES:
        if not ci[k] < abs(values[k]):
            out.append(f"{k} = {values[k]:.4g} +- {ci[k]:.3g} (95 %): the log excites it too little to tell it from 0")
    return out


def _identify(inp: SysidInputs, params: SysidParams, source: str | None, topic: str | None, notes: list[str]) -> SysidResult:
    later = np.concatenate([[True], np.diff(inp.t) > 0])
    if not later.all():  # stamps never go backwards (checked when read); repeated ones keep the first pose
        notes.append(f"{int((~later).sum())} poses repeat the stamp of the previous one: the first of each is used")
        inp = dataclasses.replace(inp, t=inp.t[later], p_W=inp.p_W[later], R_W_B=inp.R_W_B[later])
    t0 = inp.t[0]
    t = inp.t - t0
    if len(t) < 50 or len(inp.t_cmd) < 10:
        raise BadInput(source, f"too little data for identification ({len(t)} poses, {len(inp.t_cmd)} commands)", topic)
    sm = smooth_measurements(t, inp.p_W, inp.R_W_B, params.cutoff_hz)
    att_range = np.rad2deg(np.ptp(sm.att[:, :2], axis=0))
    v_range = np.ptp(sm.v, axis=0)
    if att_range.max() < params.min_attitude_range_deg and v_range.max() < params.min_speed_range_mps:
        raise BadInput(source, f"commands without motion: attitude range {att_range.max():.2g} deg, speed range {v_range.max():.2g} m/s", topic)
    t_cmd = inp.t_cmd - t0
    if not np.any(np.abs(inp.u[:, :3]) > 1e-6):
        raise BadInput(source, "commands are all zero: nothing to identify", topic)
    t_split = t[0] + (1.0 - params.validation_fraction) * (t[-1] - t[0])
    fit = t <= t_split
    n_fit, n_val = int(fit.sum()), int((~fit).sum())
    if n_fit < MIN_FIT_SAMPLES or n_val < MIN_VALIDATION_SAMPLES:
        raise BadInput(source, f"validation_fraction {params.validation_fraction:g} leaves {n_fit} poses to fit and {n_val} "
                               f"to validate (need {MIN_FIT_SAMPLES} and {MIN_VALIDATION_SAMPLES}): change it or give a longer log",
                       topic)
    t_held = t[~fit]
    if t_held[-1] - t_held[0] <= 2 * VALIDATION_DT:
        raise BadInput(source, f"the held-out part spans {t_held[-1] - t_held[0]:.3g} s: too short to validate "
                               "(raise validation_fraction or give a longer log)", topic)
    n_grid = (t_split - t[0]) / params.grid_dt_s
    require_memory(n_grid * _GRID_BYTES, "grid_dt_s", params.grid_dt_s,
                   f"the {n_grid:.3g}-point simulation grid over the {t_split - t[0]:.4g} s fit part")
    grid = np.arange(t[0], t_split, params.grid_dt_s)
    u_grid = zoh(t_cmd, inp.u, grid)
    fits: dict[str, ChannelFit] = {}
    for name, col, y in (("vz", 2, sm.v[:, 2]), ("phi", 0, sm.att[:, 0]), ("theta", 1, sm.att[:, 1])):
        if np.ptp(u_grid[:, col]) < 1e-9:
            raise BadInput(source, f"no {name} command excitation in the fit part of the log", topic)
        fits[name] = fit_first_order(grid, u_grid[:, col], t[fit], y[fit])
    drag = _fit_drag(sm, inp.p_W, fit, params)
    values = {
        "K_vz": fits["vz"].values[0], "tau_vz": fits["vz"].values[1],
        "K_phi": fits["phi"].values[0], "tau_phi": fits["phi"].values[1],
        "K_theta": fits["theta"].values[0], "tau_theta": fits["theta"].values[1],
        "A_x": drag.values[0], "A_y": drag.values[1],
    }
    ci = {
        "K_vz": fits["vz"].ci95[0], "tau_vz": fits["vz"].ci95[1],
        "K_phi": fits["phi"].ci95[0], "tau_phi": fits["phi"].ci95[1],
        "K_theta": fits["theta"].ci95[0], "tau_theta": fits["theta"].ci95[1],
        "A_x": drag.ci95[0], "A_y": drag.ci95[1],
    }
    params_out = {k: float(values[k]) for k in TABLE_NAMES}
    ci_out = {k: float(ci[k]) for k in TABLE_NAMES}
    rms = {"vz_mps": fits["vz"].rms, "phi_rad": fits["phi"].rms, "theta_rad": fits["theta"].rms,
           "a_horizontal_mps2": drag.rms}
    bad = [k for k in TABLE_NAMES if not np.isfinite(params_out[k])]
    if bad:
        raise BadInput(source, f"the fit gave no finite value for {', '.join(bad)}: the data do not determine the model", topic)
    try:
        model = BebopParams(**{FIELD[k]: v for k, v in params_out.items()}, g=params.g)
    except ParamError as exc:
        if exc.key not in FIELD.values():
            raise  # g: a parameter of this identification, not a result
        name = next(k for k, f in FIELD.items() if f == exc.key)
        raise BadInput(source, f"identified {name} = {exc.value!r}, which the model does not take ({exc.allowed}): "
                               "are the commands in the bebop_autonomy convention?", topic) from None
    notes.extend(_weak_fits(params_out, ci_out))
    t_val, meas, pred = validate(sm, t_cmd, inp.u, ~fit, model, params)
    val = {}
    for k in meas:
        e = pred[k] - meas[k]
        ss = float(np.sum((meas[k] - meas[k].mean()) ** 2))
        if not ss > 0:
            notes.append(f"validation: {k} does not vary in the held-out part: R^2 undefined")
        val[k] = {"r2": 1.0 - float(e @ e) / ss if ss > 0 else float("nan"), "rmse": float(np.sqrt(np.mean(e**2)))}
    return SysidResult(params_out, ci_out, rms, val, n_fit, n_val, t_val, meas, pred)


def validate(
    sm: Smoothed, t_cmd: FloatArray, u: FloatArray, sel: np.ndarray, model: BebopParams, params: SysidParams
) -> tuple[FloatArray, dict[str, FloatArray], dict[str, FloatArray]]:
    """Simulate the full model over consecutive windows of the held-out part, each started
    from the measured state; returns times and measured / predicted traces (vz, phi, theta,
    v_fwd, v_left). All windows are stepped together (a batch of states per time step)."""
    from mavtool.plan.model import rk4_step

    t = sm.t[sel]
    dt = VALIDATION_DT
    # a window longer than the held-out part is cut at its end anyway (steps past t[-1] are dropped)
    n_steps = max(min(round(params.validation_horizon_s / dt), int(np.ceil((t[-1] - t[0]) / dt)) + 1), 1)
    starts = np.arange(t[0], t[-1] - dt, n_steps * dt)
    if starts.size == 0:
        raise BadInput(None, f"the held-out part ({t[-1] - t[0]:.3g} s) is shorter than one {dt:g} s step: nothing to validate")
    X0 = np.concatenate([
        np.stack([np.interp(starts, sm.t, sm.p[:, i]) for i in range(3)], 1),
        np.stack([np.interp(starts, sm.t, sm.v[:, i]) for i in range(3)], 1),
        np.stack([np.interp(starts, sm.t, sm.att[:, i]) for i in range(3)], 1),
    ], axis=1)
    X = np.empty((n_steps + 1, len(starts), 9))
    X[0] = X0
    for k in range(n_steps):  # time steps of all windows at once
        X[k + 1] = rk4_step(X[k], zoh(t_cmd, u, starts + k * dt), dt, model)
    tt = starts[None, :] + dt * np.arange(n_steps + 1)[:, None]
    keep = (tt <= t[-1]).ravel()
    tt_f = tt.ravel()[keep]
    Xf = X.reshape(-1, 9)[keep]
    order = np.argsort(tt_f, kind="stable")
    tt_f, Xf = tt_f[order], Xf[order]
    vY_pred = _yaw_frame(Xf[:, 8], Xf[:, 3:5])
    vY_meas = _yaw_frame(sm.att[:, 2], sm.v)
    meas = {
        "vz": np.interp(tt_f, sm.t, sm.v[:, 2]),
        "phi": np.interp(tt_f, sm.t, sm.att[:, 0]),
        "theta": np.interp(tt_f, sm.t, sm.att[:, 1]),
        "v_fwd": np.interp(tt_f, sm.t, vY_meas[:, 0]),
        "v_left": np.interp(tt_f, sm.t, vY_meas[:, 1]),
    }
    pred = {"vz": Xf[:, 5], "phi": Xf[:, 6], "theta": Xf[:, 7], "v_fwd": vY_pred[:, 0], "v_left": vY_pred[:, 1]}
    return tt_f, meas, pred


# ----------------------------------------------------------------------------- reading


def read_sysid_inputs(path: str | Path, cmd_topic: str | None = None, body: str | None = None,
                      params: SysidParams = SysidParams()) -> tuple[SysidInputs, str, str]:
    """Commands and body poses from a log; returns (inputs, cmd topic, body topic).

    Raises:
        BadInput: missing / ambiguous topics, wrong types, NaN, stamps going backwards.
    """
    from mavtool.io.log import open_log
    from mavtool.io.poses import read_pose_topic
    from mavtool.io.stamps import ns_to_s, stamp_ns

    p = Path(path)
    with open_log(p) as log:
        if cmd_topic is None:
            cands = log.topics_by_role("cmd_vel")
            if len(cands) != 1:
                raise BadInput(p, f"give --cmd-topic (cmd_vel topics found: {', '.join(cands) or 'none'})")
            cmd_topic = cands[0]
        if body is None:
            cands = log.topics_by_role("mocap_pose")
            if len(cands) != 1:
                raise BadInput(p, f"give --body (mocap pose topics found: {', '.join(cands) or 'none'})")
            body = cands[0]
        if cmd_topic not in log.topics:
            raise BadInput(p, f"no such topic in the log (topics: {', '.join(log.topics)})", cmd_topic)
        mtype = log.topics[cmd_topic].msgtype
        if mtype not in ("geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped"):
            raise BadInput(p, f"type {mtype} is not geometry_msgs Twist / TwistStamped", cmd_topic)
        t_ns, vals = [], []
        for m in log.messages([cmd_topic]):
            msg = m.decode()
            tw = msg.twist if hasattr(msg, "twist") else msg
            t_ns.append(stamp_ns(msg.header) if hasattr(msg, "header") else m.log_time_ns)
            vals.append((tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.z))
    if not vals:
        raise BadInput(p, "command topic has no messages", cmd_topic)
    cmd = np.asarray(vals, dtype=np.float64)
    if not np.all(np.isfinite(cmd)):
        raise BadInput(p, f"NaN or infinite command at message index {int(np.argmax(~np.isfinite(cmd).all(1)))}", cmd_topic)
    tc = np.asarray(t_ns, dtype=np.int64)
    if np.any(np.diff(tc) < 0):
        raise BadInput(p, f"command stamps go backwards at message index {int(np.argmax(np.diff(tc) < 0)) + 1}", cmd_topic)
    big = np.abs(cmd) > MAX_COMMAND
    if np.any(big):
        i = int(np.argmax(big.any(axis=1)))
        raise BadInput(p, f"command {float(np.abs(cmd[i]).max()):.3g} at message index {i}: bebop_autonomy commands are "
                          f"normalised to [-1, 1] (refusing above {MAX_COMMAND:g})", cmd_topic)
    traj = read_pose_topic(p, body)
    check_positions(p, body, traj.t, traj.p_W)
    return SysidInputs(np.asarray(ns_to_s(tc)), cmd_to_inputs(cmd, params.u_max), traj.t, traj.p_W, traj.R_W_X), cmd_topic, body


def write_model_yaml(path: str | Path, result: SysidResult) -> None:
    """The fitted model as the planner's parameter YAML (section ``model``, BebopParams keys)."""
    import yaml

    from mavtool.io.output import atomic_write

    with atomic_write(path) as fh:
        fh.write("# mavtool sysid: Bebop 2 model parameters (Table A-3 layout), loadable by load_plan_params\n")
        yaml.safe_dump({"model": dataclasses.asdict(result.bebop_params())}, fh, sort_keys=False)
