"""One identification log prepared for the fits (docs/methods.md §2.5): relative time, smoothed
and raw measurements, commanded spans, excitation, and the channel segments of any windows.

Channels and their measurements:
- ``phi``, ``theta``: the attitude (rad) at the mocap stamps, from the raw rotation
  (``R_W_B = Rz(psi) Rx(phi) Ry(theta)``), compared as levels;
- ``vz`` (m/s), ``wz`` (rad/s): difference quotients of consecutive raw heights / unwrapped
  yaws, compared with the model's mean over the same interval (:mod:`mavtool.calib.sysid_delay`).
The initial value of each window comes from the smoothing splines (``cutoff_hz``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mavtool.calib.sysid_delay import Segment
from mavtool.calib.sysid_fit import Smoothed, smooth, smooth_measurements
from mavtool.calib.sysid_read import SysidInputs
from mavtool.calib.sysid_windows import EXCITATION_EPS, HeldInput, commanded_spans, excited_spans, held_input
from mavtool.errors import BadInput
from mavtool.geometry import FloatArray
from mavtool.vehicle.dynamics import euler_from_matrix

#: the four first-order channels and their column of the model inputs (phi_d, theta_d, vz_d, wz_d)
CHANNELS = ("vz", "phi", "theta", "wz")
INPUT_COL = {"phi": 0, "theta": 1, "vz": 2, "wz": 3}
#: fewest poses of a log
MIN_POSES = 50


@dataclass(frozen=True)
class LogData:
    """A log in relative time (s from its first pose): commands, poses, smoothed states, spans."""

    source: str
    topic: str | None
    t_cmd: FloatArray
    u: FloatArray
    t: FloatArray
    p_W: FloatArray
    sm: Smoothed
    att_raw: FloatArray
    """(n, 3) phi, theta, psi (psi unwrapped) of the raw rotations."""
    wz_smooth: FloatArray
    spans: FloatArray
    """(m, 2) commanded spans [start, end]."""
    excited: dict[str, np.ndarray]
    """Per channel, bool (m,): the channel's command varies in the span."""
    inputs: dict[str, HeldInput]

    def excites(self, ch: str) -> bool:
        return bool(self.excited[ch].any())


def prepare_log(inp: SysidInputs, u_max: Sequence[float], cutoff_hz: float, timeout: float, min_att_deg: float,
                min_speed: float, source: str, topic: str | None, notes: list[str]) -> LogData:
    """The log in relative time with its smoothing, spans and excitation.

    Raises:
        BadInput: too few poses or commands, or no motion at all (``min_att_deg`` deg of
            attitude range and ``min_speed`` m/s of speed range).
    """
    later = np.concatenate([[True], np.diff(inp.t) > 0])
    if not later.all():  # stamps never go backwards (checked when read); repeated ones keep the first pose
        notes.append(f"{int((~later).sum())} poses repeat the stamp of the previous one: the first of each is used")
        inp = dataclasses.replace(inp, t=inp.t[later], p_W=inp.p_W[later], R_W_B=inp.R_W_B[later])
    if len(inp.t) < MIN_POSES or len(inp.t_cmd) < 10:
        raise BadInput(source, f"too little data for identification ({len(inp.t)} poses, {len(inp.t_cmd)} commands)", topic)
    t0 = float(inp.t[0])
    t = inp.t - t0
    sm = smooth_measurements(t, inp.p_W, inp.R_W_B, cutoff_hz)
    att_range = np.rad2deg(np.ptp(sm.att, axis=0))  # roll, pitch and yaw
    v_range = np.ptp(sm.v, axis=0)
    if att_range.max() < min_att_deg and v_range.max() < min_speed:
        raise BadInput(source, f"commands without motion: attitude range {att_range.max():.2g} deg, speed range {v_range.max():.2g} m/s",
                       topic)
    t_cmd = inp.t_cmd - t0
    spans = commanded_spans(t_cmd, timeout)
    lim = np.asarray(u_max, dtype=np.float64)
    excited = {ch: excited_spans(t_cmd, inp.u[:, INPUT_COL[ch]] / lim[INPUT_COL[ch]], spans) for ch in CHANNELS}
    inputs = {ch: held_input(t_cmd, inp.u[:, INPUT_COL[ch]], timeout) for ch in CHANNELS}
    att_raw = euler_from_matrix(inp.R_W_B)
    wz_smooth = smooth(t, att_raw[:, 2], cutoff_hz, 1)[1]
    return LogData(source, topic, t_cmd, inp.u, t, inp.p_W, sm, att_raw, wz_smooth, spans, excited, inputs)


def all_commands_zero(logs: Sequence[LogData]) -> bool:
    return all(float(np.abs(lg.u).max()) <= EXCITATION_EPS for lg in logs)


def channel_windows(lg: LogData, ch: str, settle: float) -> tuple[FloatArray, FloatArray]:
    """(commanded windows, fit windows) of channel ``ch``, row for row: its excited spans, and the
    same extended by ``settle`` s (up to the next span and the last pose), within the poses."""
    sp = lg.spans
    ends = np.minimum(np.append(sp[1:, 0], np.inf), sp[:, 1] + settle)
    t_first, t_last = float(lg.t[0]), float(lg.t[-1])
    sel = lg.excited[ch]
    cmd = np.stack([np.maximum(sp[:, 0], t_first), np.minimum(sp[:, 1], t_last)], axis=1)[sel]
    fit = np.stack([np.maximum(sp[:, 0], t_first), np.minimum(ends, t_last)], axis=1)[sel]
    keep = cmd[:, 1] > cmd[:, 0]
    return cmd[keep], fit[keep]


def segments(lg: LogData, ch: str, windows: FloatArray) -> list[Segment]:
    """The channel's measurement segments of ``windows`` (m, 2) (module docstring)."""
    out = []
    t = lg.t
    for a, b in windows:  # windows, not samples
        sel = np.flatnonzero((t >= a) & (t <= b))
        if sel.size < 3:
            continue
        if ch in ("phi", "theta"):
            col = 0 if ch == "phi" else 1
            y = lg.att_raw[sel, col]
            y0 = float(np.interp(a, t, lg.sm.att[:, col]))
            out.append(Segment(lg.inputs[ch], float(a), float(b), y0, t[sel], t[sel], y))
        else:
            q = lg.p_W[:, 2] if ch == "vz" else lg.att_raw[:, 2]
            rate = lg.sm.v[:, 2] if ch == "vz" else lg.wz_smooth
            lo, hi = sel[:-1], sel[1:]
            y = (q[hi] - q[lo]) / (t[hi] - t[lo])
            out.append(Segment(lg.inputs[ch], float(a), float(b), float(np.interp(a, t, rate)), t[lo], t[hi], y))
    return out


def n_samples(segs: Sequence[Segment]) -> int:
    return int(sum(len(s.y) for s in segs))
