"""Platform identification of the Bebop 2 model (App. A-4, docs/methods.md §2, Table A-3).

From logged velocity commands (converted to model inputs with the input limits ``u_max``,
:mod:`mavtool.vehicle.cmd_vel`) and mocap poses of the body (marker frame taken as the
body frame B, FLU), read by :mod:`mavtool.calib.sysid_read`:

1. Smoothing splines of the positions give the velocity; attitude (phi, theta, psi) from
   ``R_W_B = Rz(psi) Rx(phi) Ry(theta)`` (the model's convention,
   :func:`mavtool.vehicle.dynamics.attitude_matrix`), splined likewise (``cutoff_hz``).
2. First-order loops (K, tau) for vz, phi and theta: output-error least squares of the
   exact zero-order-hold response on a ``grid_dt_s`` grid.
3. Drag A_x, A_y: linear least squares of the horizontal equation, every term through the
   slower smoothing spline (``drag_cutoff_hz``).
4. 95 % confidence intervals inflated by the residuals' integrated autocorrelation.
5. Validation on the held-out end of the log: the full model (numpy RK4 of
   :mod:`mavtool.vehicle.dynamics`) simulated from the measured state over windows of
   ``validation_horizon_s``, R^2 and RMSE of vz, phi, theta and the yaw-frame velocities.

Steps 1-4 are :mod:`mavtool.calib.sysid_fit`. Units: s, m, m/s, rad.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from mavtool.calib.sysid_fit import (
    TAU_BOUNDS,
    ChannelFit,
    Smoothed,
    fit_drag_from_measurements,
    fit_first_order,
    smooth_measurements,
    yaw_frame,
    zoh,
)
from mavtool.calib.sysid_read import SysidInputs
from mavtool.diagnostics import collect_numeric_warnings
from mavtool.errors import BadInput, ParamError
from mavtool.geometry import FloatArray
from mavtool.params import Params, params_from_yaml
from mavtool.resources import require_memory
from mavtool.vehicle.params import BEBOP_LIMITS, TABLE_A3, BebopParams, table_a3_name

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

    u_max: tuple[float, float, float, float] = BEBOP_LIMITS.u_max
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
        """The fitted values as the vehicle's model parameters."""
        return BebopParams.from_table_a3(self.params, g=g)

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
    for k in TABLE_A3:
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
    drag = fit_drag_from_measurements(sm, inp.p_W, fit, params.drag_cutoff_hz, params.g)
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
    params_out = {k: float(values[k]) for k in TABLE_A3}
    ci_out = {k: float(ci[k]) for k in TABLE_A3}
    rms = {"vz_mps": fits["vz"].rms, "phi_rad": fits["phi"].rms, "theta_rad": fits["theta"].rms,
           "a_horizontal_mps2": drag.rms}
    bad = [k for k in TABLE_A3 if not np.isfinite(params_out[k])]
    if bad:
        raise BadInput(source, f"the fit gave no finite value for {', '.join(bad)}: the data do not determine the model", topic)
    try:
        model = BebopParams.from_table_a3(params_out, g=params.g)
    except ParamError as exc:
        if exc.key not in TABLE_A3.values():
            raise  # g: a parameter of this identification, not a result
        name = table_a3_name(exc.key)
        raise BadInput(source, f"identified {name} = {exc.value!r}, which the model does not take ({exc.allowed}): "
                               "are the commands in the bebop_autonomy convention?", topic) from exc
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
    from mavtool.vehicle.dynamics import rk4_step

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
    vY_pred = yaw_frame(Xf[:, 8], Xf[:, 3:5])
    vY_meas = yaw_frame(sm.att[:, 2], sm.v)
    meas = {
        "vz": np.interp(tt_f, sm.t, sm.v[:, 2]),
        "phi": np.interp(tt_f, sm.t, sm.att[:, 0]),
        "theta": np.interp(tt_f, sm.t, sm.att[:, 1]),
        "v_fwd": np.interp(tt_f, sm.t, vY_meas[:, 0]),
        "v_left": np.interp(tt_f, sm.t, vY_meas[:, 1]),
    }
    pred = {"vz": Xf[:, 5], "phi": Xf[:, 6], "theta": Xf[:, 7], "v_fwd": vY_pred[:, 0], "v_left": vY_pred[:, 1]}
    return tt_f, meas, pred


def write_model_yaml(path: str | Path, result: SysidResult) -> None:
    """The fitted model as the planner's parameter YAML (section ``model``, :class:`~mavtool.vehicle.params.BebopParams` keys)."""
    import yaml

    from mavtool.io.output import atomic_write

    with atomic_write(path) as fh:
        fh.write("# mavtool sysid: Bebop 2 model parameters (Table A-3 layout), loadable by load_plan_params\n")
        yaml.safe_dump({"model": dataclasses.asdict(result.bebop_params())}, fh, sort_keys=False)
