"""Fitting steps of the Bebop 2 identification (:mod:`mavtool.calib.sysid`): smoothing, the drag
and the confidence intervals (the first-order loops: :mod:`mavtool.calib.sysid_delay`).

- Smoothing splines (scipy ``make_smoothing_spline``) of position and attitude. The spline's
  weight is set from a cut-off frequency: with sample spacing h the sum of squares is about
  ``(1/h) int (y - f)^2 dt``, so the smoother's response is ``1 / (1 + lam h (2 pi f)^4)`` and
  ``lam = 1 / (h (2 pi f_c)^4)`` (scipy's GCV choice is O(n^2) here).
- Drag A_x, A_y: linear least squares of the model's horizontal equation in W,
  ``Rz(psi) a_tilt - dv_W/dt = A_x e_fwd v_fwd + A_y e_left v_left`` (a_tilt from the measured
  attitude, e_fwd / e_left the yaw frame's axes), with every term passed through the same
  slower smoothing spline so that the twice-differentiated mocap noise stays small and both
  sides see the same filter.
- 95 % confidence intervals from the residual variance and the Jacobian, inflated by the
  residuals' integrated autocorrelation (coloured residuals would otherwise give CIs too narrow).

Units: s, m, m/s, rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavtool.geometry import FloatArray
from mavtool.vehicle.dynamics import euler_from_matrix

#: bounds of the time constants in the output-error fit (s): a value at a bound is not identified
TAU_BOUNDS = (1e-3, 10.0)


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


def ci_from_jacobian(x: FloatArray, J: FloatArray, res: FloatArray) -> ChannelFit:
    """Estimates ``x`` with 95 % half-widths from the Jacobian ``J`` (m, k) and residuals ``res`` (m,) (module docstring)."""
    n, k = J.shape
    s2 = float(res @ res) / max(n - k, 1)
    cov = np.linalg.pinv(J.T @ J) * s2 * _inflation(res)
    return ChannelFit(np.asarray(x, dtype=np.float64), 1.959964 * np.sqrt(np.clip(np.diag(cov), 0, None)), float(np.sqrt(np.mean(res**2))))


def fit_drag(y: FloatArray, X: FloatArray) -> ChannelFit:
    """(A_x, A_y) of ``y = X (A_x, A_y)`` by linear least squares (y (m,), X (m, 2))."""
    A = np.asarray(np.linalg.lstsq(X, y, rcond=None)[0], dtype=np.float64)
    return ci_from_jacobian(A, X, y - X @ A)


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
    """Smoothing-spline weight for a cut-off frequency (Hz) at the median spacing of ``t`` (s) (module docstring)."""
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


def drag_rows(sm: Smoothed, p_W: FloatArray, sel: np.ndarray, drag_cutoff_hz: float, g: float) -> tuple[FloatArray, FloatArray]:
    """Rows (y (2m,), X (2m, 2)) of the horizontal equation in W at the samples ``sel`` (bool (n,)),
    every term smoothed at ``drag_cutoff_hz`` (Hz); ``g`` gravity (m/s^2), ``p_W`` (n, 3) raw positions (m)."""
    t, fc = sm.t, drag_cutoff_hz
    phi, theta, psi = sm.att[:, 0], sm.att[:, 1], sm.att[:, 2]
    c, s = np.cos(psi), np.sin(psi)
    a_fwd, a_left = g * np.tan(theta) / np.cos(phi), -g * np.tan(phi)
    v_Y = yaw_frame(psi, sm.v)
    tilt_W = [c * a_fwd - s * a_left, s * a_fwd + c * a_left]
    reg_x = [c * v_Y[:, 0], s * v_Y[:, 0]]  # e_fwd v_fwd (x, y components)
    reg_y = [-s * v_Y[:, 1], c * v_Y[:, 1]]  # e_left v_left
    y, X = [], []
    for i in range(2):
        acc = smooth(t, p_W[:, i], fc, 2)[2]
        y.append(smooth(t, tilt_W[i], fc)[0][sel] - acc[sel])
        X.append(np.stack([smooth(t, reg_x[i], fc)[0][sel], smooth(t, reg_y[i], fc)[0][sel]], axis=1))
    return np.concatenate(y), np.concatenate(X)


def yaw_frame(psi: FloatArray, v: FloatArray) -> FloatArray:
    """Horizontal velocities (n, 2) (forward, left) in the yaw frame of ``psi`` (n,) rad from W velocities (n, >= 2)."""
    c, s = np.cos(psi), np.sin(psi)
    return np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]], axis=1)
