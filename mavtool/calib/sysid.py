"""Platform identification of the Bebop 2 model (App. A-4, docs/methods.md §2.5, Table A-3)
from one or more logs of velocity commands and mocap poses.

1. Each log (:mod:`mavtool.calib.sysid_logs`): commands converted with the command scaling
   ``u_max`` and held with the driver's timeout ``cmd_timeout_s`` (:mod:`mavtool.calib.sysid_windows`);
   commanded spans; per channel (vz, phi, theta, wz) the spans in which its command varies.
2. Each channel is fitted jointly from every fit log that excites it, over its commanded
   spans plus ``settle_s``: first-order loop with input delay (K, tau, d) by output-error least
   squares (:mod:`mavtool.calib.sysid_delay`). A channel no log excites is not identified.
3. Drag A_x, A_y: linear least squares of the horizontal equation (:mod:`mavtool.calib.sysid_fit`)
   over the fit windows of the logs whose forward / left velocity varies (``min_speed_range_mps``).
4. Identifiability per parameter (:mod:`mavtool.calib.sysid_rules`): not identified values are
   reported as None with their reason.
5. Validation per channel: the fitted first-order model with its delay simulated from the
   measured start of each commanded window (pieces of at most ``validation_horizon_s``), on the ``validate`` logs when given, else on the
   held-out last ``validation_fraction`` of each fit log's commanded time
   (:mod:`mavtool.calib.sysid_validate`).

Units: s, m, m/s, rad, rad/s.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from mavtool.calib.sysid_delay import Segment, fit_delayed
from mavtool.calib.sysid_fit import TAU_BOUNDS, drag_rows, fit_drag
from mavtool.calib.sysid_logs import (
    CHANNELS,
    LogData,
    all_commands_zero,
    channel_windows,
    n_samples,
    prepare_log,
    segments,
)
from mavtool.calib.sysid_read import SysidInputs
from mavtool.calib.sysid_rules import NO_EXCITATION, not_identified, reasons_for
from mavtool.calib.sysid_validate import validate_channel
from mavtool.calib.sysid_windows import chunk_windows, extend_uncut, in_windows, split_held_out
from mavtool.diagnostics import collect_numeric_warnings
from mavtool.errors import BadInput, ParamError
from mavtool.geometry import FloatArray
from mavtool.params import Params, params_from_yaml
from mavtool.resources import require_memory
from mavtool.vehicle.params import BEBOP_LIMITS, TABLE_A3, BebopParams

__all__ = ["TAU_BOUNDS", "SysidParams", "SysidResult", "identify", "identify_logs", "write_model_yaml"]

#: fewest samples of a channel's fit windows and of its held-out part
MIN_FIT_SAMPLES = 50
MIN_VALIDATION_SAMPLES = 10
#: physical ranges of the command scaling (what a normalised command of 1 may mean)
MAX_TILT_DEG, MAX_VZ, MAX_YAW_RATE_DEG = 35.0, 6.0, 360.0
#: bytes per point of a simulation grid (cell inputs, two responses, their integral)
_GRID_BYTES = 48
#: parameter names per channel
CHANNEL_PARAMS = {"vz": ("K_vz", "tau_vz"), "phi": ("K_phi", "tau_phi"), "theta": ("K_theta", "tau_theta"),
                  "wz": ("K_wz", "tau_wz")}
PARAM_NAMES = ("K_vz", "K_phi", "K_theta", "tau_vz", "tau_phi", "tau_theta", "A_x", "A_y", "K_wz", "tau_wz")
DELAY_NAMES = tuple(f"delay_{c}" for c in CHANNELS)


@dataclass(frozen=True)
class SysidParams(Params):
    """Identification settings.

    ``u_max`` = (tilt rad, tilt rad, vz m/s, yaw rate rad/s) that a normalised command of 1
    means (bebop_autonomy's max tilt, max vertical speed, max rotation speed; default: the
    planner's input limits 12 deg, 1 m/s, 90 deg/s); tilts in (0, 35] deg, vz in (0, 6] m/s,
    yaw rate in (0, 360] deg/s.
    ``cmd_timeout_s``: a command holds at most this long without a newer one, then the input is
    hover (default 0.2 s: bebop_autonomy's ``cmd_vel_timeout``).
    ``settle_s``: how long after a commanded span its fit window goes on (s; default 0: after the
    stream stops the autopilot brakes, its attitude is not the response to a zero command, and
    the span already ends ``cmd_timeout_s`` after the last command).
    ``max_delay_s``: upper bound of the input delays (s, (0, 1]); ``delay_resolution_s``: a delay
    whose 95 % half-width is below max(|delay|, this) is identified (s).
    ``validation_fraction``: share of each fit log's commanded time (at its end) held out for
    validation when no validation logs are given, in (0, 1);
    ``validation_horizon_s``: longest validation simulation (s): longer validation windows are cut
    into pieces of at most this, each simulated from its measured start;
    ``grid_dt_s``: step of the simulation of the first-order loops (s, at most 0.1 s);
    ``cutoff_hz``: cut-off of the smoothing splines (initial values, validation traces);
    ``drag_cutoff_hz``: the slower cut-off of the drag regression (not above ``cutoff_hz``), both in
    [0.01, 1000] Hz; ``min_attitude_range_deg`` / ``min_speed_range_mps``: below both, the log has
    no motion; a horizontal velocity (yaw frame) varying less than ``min_speed_range_mps`` in a
    log does not excite its drag coefficient there; ``g``: gravity (m/s^2).
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "u_max": "> 0",
        "cmd_timeout_s": "> 0",
        "settle_s": ">= 0",
        "max_delay_s": "(0, 1]",
        "delay_resolution_s": ">= 0",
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
    cmd_timeout_s: float = 0.2
    settle_s: float = 0.0
    max_delay_s: float = 0.5
    delay_resolution_s: float = 0.01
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
        self.require(max(self.u_max[:2]) <= math.radians(MAX_TILT_DEG) * (1 + 1e-12), "u_max",
                     f"tilt limits (rad) in (0, {math.radians(MAX_TILT_DEG):.4g}] ({MAX_TILT_DEG:g} deg): was it given in degrees?")
        self.require(self.u_max[2] <= MAX_VZ, "u_max", f"the vertical speed limit (m/s) must be in (0, {MAX_VZ:g}]")
        self.require(self.u_max[3] <= math.radians(MAX_YAW_RATE_DEG) * (1 + 1e-12), "u_max",
                     f"the yaw rate limit (rad/s) must be in (0, {math.radians(MAX_YAW_RATE_DEG):.4g}] ({MAX_YAW_RATE_DEG:g} deg/s)")
        self.require(self.drag_cutoff_hz <= self.cutoff_hz, "drag_cutoff_hz",
                     f"must be <= cutoff_hz ({self.cutoff_hz:g} Hz): the drag regression is the slower smoother")

    @classmethod
    def from_yaml(cls, path: str | Path) -> SysidParams:
        """From a YAML file of these keys; BadInput for a file that is not UTF-8 YAML,
        ParamError naming the file and the key for a bad value."""
        return params_from_yaml(cls, path)

    def command_scaling(self) -> dict[str, float]:
        """What a command of 1 means: max tilt (deg; roll and pitch), max vz (m/s), max yaw rate (deg/s)."""
        return {"max_tilt_deg": math.degrees(self.u_max[0]), "max_tilt_pitch_deg": math.degrees(self.u_max[1]),
                "max_vz": float(self.u_max[2]), "max_yaw_rate_deg": math.degrees(self.u_max[3])}


@dataclass(frozen=True)
class SysidResult:
    """Identified parameters (None: not identified), CIs, validation metrics and the traces for the plots.

    ``params`` / ``ci95``: Table A-3's eight and the yaw-rate loop's K_wz, tau_wz (``ci95`` also the
    delays); ``delay_s``: per channel; ``identified`` / ``reasons``: per parameter (delays as
    delay_<channel>), reasons of those not identified; ``validation``: per channel R^2 and RMSE;
    ``t_trace`` / ``measured`` / ``predicted``: per channel the validation traces (windows end
    to end, NaN between them; ``t_val`` is used for channels without their own times).
    """

    params: dict[str, float | None]
    ci95: dict[str, float | None]
    fit_rms: dict[str, float]
    validation: dict[str, dict[str, float]]
    n_fit: int
    n_val: int
    t_val: FloatArray
    measured: dict[str, FloatArray]
    predicted: dict[str, FloatArray]
    warnings: tuple[str, ...] = ()
    """One-line texts on what makes the result weak (a validation channel without variation,
    repeated stamps, numerics)."""
    identified: dict[str, bool] = field(default_factory=dict)
    reasons: dict[str, str] = field(default_factory=dict)
    delay_s: dict[str, float | None] = field(default_factory=dict)
    command_scaling: dict[str, float] = field(default_factory=dict)
    t_trace: dict[str, FloatArray] = field(default_factory=dict)
    logs: tuple[dict[str, Any], ...] = ()
    g: float = 9.81

    def model_fields(self) -> dict[str, float]:
        """The identified values as :class:`~mavtool.vehicle.params.BebopParams` fields (only those)."""
        out = {f: float(v) for name, f in TABLE_A3.items() if (v := self.params.get(name)) is not None}
        out.update({f"delay_{c}": float(d) for c, d in self.delay_s.items() if d is not None})
        return out

    def not_identified_fields(self) -> list[str]:
        """The BebopParams fields the data did not determine (plan keeps its defaults for them)."""
        have = self.model_fields()
        return [f for f in (*TABLE_A3.values(), *DELAY_NAMES) if f not in have]

    def bebop_params(self, g: float | None = None) -> BebopParams:
        """The identified values on the model's defaults (what plan flies with the --params-yaml)."""
        return BebopParams(**self.model_fields(), g=self.g if g is None else g)

    def to_dict(self) -> dict[str, Any]:
        return {
            "params": self.params,
            "ci95": self.ci95,
            "identified": self.identified,
            "reasons": self.reasons,
            "delay_s": self.delay_s,
            "command_scaling": self.command_scaling,
            "validation": self.validation,
            "fit_rms": self.fit_rms,
            "samples": {"fit": self.n_fit, "validation": self.n_val},
            "model": dataclasses.asdict(self.bebop_params()),
            "logs": list(self.logs),
            "warnings": list(self.warnings),
        }


def _weak_fits(values: dict[str, float], ci: dict[str, float]) -> list[str]:
    """One line per value that is not identified (:func:`mavtool.calib.sysid_rules.not_identified`)."""
    return [f"{k} = {values[k]:.4g}: not identified: {r}" for k, r in reasons_for(values, ci).items()]


@dataclass(frozen=True)
class LogIn:
    """One log's inputs with its name (for messages) and mocap topic."""

    inputs: SysidInputs
    source: str
    topic: str | None = None


def identify(inp: SysidInputs, params: SysidParams = SysidParams(), source: str | None = None, topic: str | None = None) -> SysidResult:
    """:func:`identify_logs` of one log, validated on its held-out end."""
    return identify_logs([LogIn(inp, str(source), topic)], (), params)


def identify_logs(fit: Sequence[LogIn], validate: Sequence[LogIn] = (), params: SysidParams = SysidParams()) -> SysidResult:
    """Fit every channel some ``fit`` log excites; validate on ``validate`` (or the held-out ends).

    ``warnings`` of the result name what makes it weak; numpy's RuntimeWarnings end up there too.

    Raises:
        BadInput: a log with too few samples or no motion, no channel excited in any fit log,
            a held-out part too short, or identified values the model cannot take.
        ParamError: a ``grid_dt_s`` whose simulation grid does not fit in memory.
    """
    numeric: list[str] = []
    notes: list[str] = []
    with collect_numeric_warnings(numeric, str(fit[0].source) if fit else None):
        res = _identify(fit, validate, params, notes)
    return dataclasses.replace(res, warnings=(*notes, *numeric))


def _prepare(items: Sequence[LogIn], params: SysidParams, notes: list[str]) -> list[LogData]:
    return [prepare_log(it.inputs, params.u_max, params.cutoff_hz, params.cmd_timeout_s, params.min_attitude_range_deg,
                        params.min_speed_range_mps, it.source, it.topic, notes) for it in items]


def _identify(fit_in: Sequence[LogIn], val_in: Sequence[LogIn], params: SysidParams, notes: list[str]) -> SysidResult:
    fit_logs = _prepare(fit_in, params, notes)
    val_logs = _prepare(val_in, params, notes)
    first = fit_logs[0]
    if all_commands_zero(fit_logs):
        raise BadInput(first.source, "commands are all zero: nothing to identify", first.topic)
    if not any(lg.excites(ch) for lg in fit_logs for ch in CHANNELS):
        raise BadInput(first.source, f"no channel ({', '.join(CHANNELS)}) varies its command in any commanded span: "
                                     "nothing to identify", first.topic)
    held_out = not val_logs
    # windows per channel and log: (fit windows, validation windows)
    fit_w: dict[str, list[tuple[LogData, FloatArray]]] = {ch: [] for ch in CHANNELS}
    val_w: dict[str, list[tuple[LogData, FloatArray]]] = {ch: [] for ch in CHANNELS}
    for lg in fit_logs:
        for ch in CHANNELS:
            if not lg.excites(ch):
                continue
            cmd_w, ext_w = channel_windows(lg, ch, params.settle_s)
            if held_out:
                f_w, h_w = split_held_out(cmd_w, params.validation_fraction)
                fit_w[ch].append((lg, extend_uncut(f_w, cmd_w, ext_w)))
                val_w[ch].append((lg, h_w))
            else:
                fit_w[ch].append((lg, ext_w))
    for lg in val_logs:
        for ch in CHANNELS:
            if lg.excites(ch):
                val_w[ch].append((lg, channel_windows(lg, ch, 0.0)[0]))
    total = sum(float(np.sum(w[:, 1] - w[:, 0])) for ch in CHANNELS for _, w in fit_w[ch])
    n_grid = total / params.grid_dt_s
    require_memory(n_grid * _GRID_BYTES, "grid_dt_s", params.grid_dt_s,
                   f"the {n_grid:.3g}-point simulation grids over the {total:.4g} s of fit windows")

    values: dict[str, float] = {}
    ci: dict[str, float] = {}
    reasons: dict[str, str] = {}
    rms: dict[str, float] = {}
    fitted: dict[str, tuple[float, float, float]] = {}
    n_fit = n_val = 0
    for ch in CHANNELS:
        kname, tname = CHANNEL_PARAMS[ch]
        dname = f"delay_{ch}"
        segs: list[Segment] = [s for lg, w in fit_w[ch] for s in segments(lg, ch, w)]
        if not fit_w[ch]:
            reasons.update(dict.fromkeys((kname, tname, dname), NO_EXCITATION))
            continue
        if held_out:
            nv = sum(n_samples(segments(lg, ch, w)) for lg, w in val_w[ch])
            if n_samples(segs) < MIN_FIT_SAMPLES or nv < MIN_VALIDATION_SAMPLES:
                lg = fit_w[ch][0][0]
                raise BadInput(lg.source, f"validation_fraction {params.validation_fraction:g} leaves {n_samples(segs)} {ch} samples "
                                          f"to fit and {nv} to validate (need {MIN_FIT_SAMPLES} and {MIN_VALIDATION_SAMPLES}): "
                                          "change it or give a longer log", lg.topic)
        elif n_samples(segs) < MIN_FIT_SAMPLES:
            reasons.update(dict.fromkeys((kname, tname, dname), f"{n_samples(segs)} samples in its commanded windows "
                                                                f"(fewer than {MIN_FIT_SAMPLES})"))
            continue
        cf = fit_delayed(segs, params.grid_dt_s, params.max_delay_s)
        K, tau, d = (float(v) for v in cf.values)
        fitted[ch] = (K, tau, d)
        values.update({kname: K, tname: tau, dname: d})
        ci.update({kname: float(cf.ci95[0]), tname: float(cf.ci95[1]), dname: float(cf.ci95[2])})
        rms[ch] = cf.rms
        n_fit += n_samples(segs)
    _drag(fit_w, params, values, ci, reasons, rms)
    for k in values:
        if k not in reasons:
            r = not_identified(k, values[k], ci[k], params.max_delay_s, params.delay_resolution_s)
            if r is not None:
                reasons[k] = r
    out_params: dict[str, float | None] = {k: (values[k] if k in values and k not in reasons else None) for k in PARAM_NAMES}
    delays: dict[str, float | None] = {c: (values[f"delay_{c}"] if f"delay_{c}" not in reasons else None) for c in CHANNELS}
    _check_model(out_params, delays, params, first)
    validation: dict[str, dict[str, float]] = {}
    t_trace: dict[str, FloatArray] = {}
    meas: dict[str, FloatArray] = {}
    pred: dict[str, FloatArray] = {}
    for ch, (K, tau, d) in fitted.items():
        segs = [s for lg, w in val_w[ch] for s in segments(lg, ch, chunk_windows(w, params.validation_horizon_s))]
        if not segs:
            notes.append(f"validation: no {'validation log' if not held_out else 'held-out window'} excites {ch}: not validated")
            continue
        v = validate_channel(segs, K, tau, d, params.grid_dt_s, params.cutoff_hz)
        validation[ch] = {"r2": v.r2, "rmse": v.rmse}
        if not np.isfinite(v.r2):
            notes.append(f"validation: {ch} does not vary in the validation windows: R^2 undefined")
        t_trace[ch], meas[ch], pred[ch] = v.t, v.measured, v.predicted
        n_val += v.n
    names = (*PARAM_NAMES, *DELAY_NAMES)
    return SysidResult(
        params=out_params,
        ci95={k: (ci[k] if k in ci else None) for k in names},
        fit_rms=rms,
        validation=validation,
        n_fit=n_fit,
        n_val=n_val,
        t_val=next(iter(t_trace.values()), np.zeros(0)),
        measured=meas,
        predicted=pred,
        identified={k: k not in reasons and k in values for k in names},
        reasons={k: reasons[k] for k in names if k in reasons},
        delay_s=delays,
        command_scaling=params.command_scaling(),
        t_trace=t_trace,
        logs=tuple(_log_summary(lg, role) for role, lgs in (("fit", fit_logs), ("validate", val_logs)) for lg in lgs),
        g=params.g,
    )


def _drag(fit_w: Mapping[str, list[tuple[LogData, FloatArray]]], params: SysidParams, values: dict[str, float],
          ci: dict[str, float], reasons: dict[str, str], rms: dict[str, float]) -> None:
    """A_x, A_y from the fit windows (union over the channels) of the logs whose yaw-frame velocities vary."""
    from mavtool.calib.sysid_fit import yaw_frame

    per_log: dict[int, tuple[LogData, list[FloatArray]]] = {}
    for ch in CHANNELS:
        for lg, w in fit_w[ch]:
            per_log.setdefault(id(lg), (lg, []))[1].append(w)
    ys, Xs = [], []
    excited: np.ndarray = np.zeros(2, dtype=bool)
    for lg, ws in per_log.values():
        sel = in_windows(lg.t, np.concatenate(ws))
        if sel.sum() < MIN_FIT_SAMPLES:
            continue
        vY = yaw_frame(lg.sm.att[:, 2], lg.sm.v)[sel]
        exc = np.ptp(vY, axis=0) >= params.min_speed_range_mps
        if not exc.any():
            continue
        excited |= exc
        y, X = drag_rows(lg.sm, lg.p_W, sel, params.drag_cutoff_hz, params.g)
        ys.append(y)
        Xs.append(X)
    for name, exc_i in zip(("A_x", "A_y"), excited.tolist(), strict=True):
        if not exc_i:
            reasons[name] = NO_EXCITATION
    if not excited.any():
        return
    cols = np.flatnonzero(excited)
    fd = fit_drag(np.concatenate(ys), np.concatenate(Xs)[:, cols])
    for j, col in enumerate(cols.tolist()):
        values[("A_x", "A_y")[col]], ci[("A_x", "A_y")[col]] = float(fd.values[j]), float(fd.ci95[j])
    rms["a_horizontal_mps2"] = fd.rms


def _check_model(p: Mapping[str, float | None], delays: Mapping[str, float | None], params: SysidParams, lg: LogData) -> None:
    """BadInput for identified values the model does not take (a negative gain: another command convention?)."""
    fields = {f: float(v) for name, f in TABLE_A3.items() if (v := p.get(name)) is not None}
    fields.update({f"delay_{c}": float(d) for c, d in delays.items() if d is not None})
    try:
        BebopParams(**fields, g=params.g)
    except ParamError as exc:
        if exc.key == "g":
            raise
        name = next((n for n, f in TABLE_A3.items() if f == exc.key), exc.key)
        raise BadInput(lg.source, f"identified {name} = {exc.value!r}, which the model does not take ({exc.allowed}): "
                                  "are the commands in the bebop_autonomy convention?", lg.topic) from exc
    for k in ("K_wz",):
        v = p.get(k)
        if v is not None and not v > 0:
            raise BadInput(lg.source, f"identified {k} = {v!r}, which the model does not take (> 0): "
                                      "are the commands in the bebop_autonomy convention?", lg.topic)


def _log_summary(lg: LogData, role: str) -> dict[str, Any]:
    return {"path": lg.source, "role": role, "commanded_s": float(np.sum(lg.spans[:, 1] - lg.spans[:, 0])),
            "spans": len(lg.spans), "excited": [ch for ch in CHANNELS if lg.excites(ch)]}


def write_model_yaml(path: str | Path, result: SysidResult) -> None:
    """The identified values as the planner's parameter YAML (section ``model``,
    :class:`~mavtool.vehicle.params.BebopParams` keys), with a comment naming those not identified."""
    import yaml

    from mavtool.io.output import atomic_write

    missing = result.not_identified_fields()
    with atomic_write(path) as fh:
        fh.write("# mavtool sysid: Bebop 2 model parameters (Table A-3 names as BebopParams fields), loadable by load_plan_params\n")
        fh.write("# command scaling: " + ", ".join(f"{k} {v:g}" for k, v in result.command_scaling.items()) + "\n")
        if missing:
            fh.write(f"# not identified (plan keeps its defaults): {', '.join(missing)}\n")
        yaml.safe_dump({"model": result.model_fields()}, fh, sort_keys=False)
