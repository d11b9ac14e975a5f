"""The time offset between an estimate's clock and its ground truth's, from angular rates.

Sign: ``value`` [s] is ADDED to the estimate's stamps to put them on the ground-truth
clock, ``t_gt = t_est + value`` (the convention of ``EvalParams.t_offset``).

Method (docs/methods.md §3.9, "time offset between clocks"):

1. Each trajectory's orientations are slerp-resampled on a uniform grid of its own clock with
   the step ``h``: the slower trajectory's median stamp spacing, at least ``window``
   (:data:`WINDOW_S`; rate noise grows as 1 / h), and the angular-rate magnitude
   ``|log(R_k^T R_{k+1})| / h`` [rad/s] is taken between grid neighbours. The magnitude does
   not depend on the world or body frame, so estimates in another frame need no extrinsic.
2. Coarse: the normalised cross-correlation of the two rate series over the lags
   ``-max_lag .. +max_lag`` in steps of h (masked sums by FFT, over the overlap only), its
   peak refined by a parabola through the peak and its neighbours.
3. Fine: the slower trajectory keeps its own samples: rates between samples k and k + s about
   h apart, for every k (overlapping windows that share no end sample); the faster one, its
   orientations first averaged over about one step of the slower (a symmetric tangent-space
   mean: white noise interpolated at a shifted phase would make the cost ripple with the phase
   by more than the signal's curvature), is slerp-resampled over the same spans shifted by
   tau, and the sum of squared differences
   ``S(tau) = sum_k (w_slow,k - w_fast(t_k +- tau))^2`` is evaluated at 41 offsets evenly
   within one step h of the coarse peak (on the samples that overlap for all of them); its
   smallest sample (not on the bracket's edge) is the centre of a least-squares parabola
   through S within h / 4, whose vertex is tau.
4. Uncertainty: ``std = sqrt(2 sigma^2 / S'')`` with ``S''`` the last parabola's curvature and
   ``sigma^2 = S(tau) / (n - 1)`` the residual variance, scaled by the residuals' integrated
   autocorrelation time (fewer independent samples than n). An offset whose std exceeds a
   quarter of the rate window h is refused as not determined.

Errors (:class:`~mavtool.metrics.checks.EvalInputError`): an overlap shorter than
:data:`MIN_OVERLAP_S`, fewer than :data:`MIN_SAMPLES` rate samples, a ground-truth rate
whose standard deviation is below :data:`MIN_RATE_STD` (too little rotation
to tell), a correlation peak below :data:`MIN_PEAK_NCC`, or a peak on the edge of the
lag window (the offset may lie outside it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mavtool.geometry import FloatArray, rotation_angle
from mavtool.lie import interpolate_poses, so3_exp, so3_log
from mavtool.metrics.checks import EvalInputError
from mavtool.trajectory import Trajectory

#: default half-width of the lag window searched [s]
MAX_LAG_S = 1.0
#: default shortest window of the angular rates [s]: rate noise grows as 1 / window
WINDOW_S = 0.1
#: shortest overlap of the two trajectories (at the coarse peak) [s]
MIN_OVERLAP_S = 2.0
#: fewest rate samples in the overlap
MIN_SAMPLES = 20
#: the ground-truth angular-rate magnitude must vary by at least this (std) [rad/s]
MIN_RATE_STD = 0.05
#: the normalised cross-correlation must reach this at its peak
MIN_PEAK_NCC = 0.3
METHOD = "angular-rate xcorr+refine"
#: an offset whose 1-sigma exceeds this many rate windows h is not determined
MAX_STD_STEPS = 0.25
#: offsets the SSD is evaluated at, evenly over +-1 step around the coarse peak
_N_TAUS = 41


@dataclass(frozen=True)
class TimeOffset:
    """``value`` [s] added to the estimate's stamps (t_gt = t_est + value), its 1-sigma ``std`` [s]."""

    value: float
    std: float
    method: str = METHOD
    ncc: float = float("nan")

    def to_dict(self) -> dict[str, Any]:
        return {"value": self.value, "std": self.std, "method": self.method}


@dataclass(frozen=True)
class RateSeries:
    """Angular-rate magnitudes ``w`` [rad/s] at the uniform times ``t0 + (k + 1/2) h`` [s]."""

    t0: float
    h: float
    w: FloatArray

    @property
    def t(self) -> FloatArray:
        return self.t0 + (np.arange(len(self.w)) + 0.5) * self.h


def median_step(traj: Trajectory) -> float:
    """The median spacing of the distinct stamps [s] (inf for fewer than two)."""
    d = np.diff(np.unique(traj.t))
    return float(np.median(d)) if len(d) else float("inf")


def rate_series(traj: Trajectory, h: float) -> RateSeries:
    """The angular-rate magnitudes of ``traj`` on a uniform grid of step ``h`` [s] (see module)."""
    t, first = np.unique(traj.t, return_index=True)
    n = int(np.floor((t[-1] - t[0]) / h)) + 1 if len(t) > 1 else 0
    grid = t[0] + h * np.arange(n)
    T, _ = interpolate_poses(t, traj.T_W_X[first], grid, max_gap_s=np.inf)
    R = T[:, :3, :3]
    w = rotation_angle(np.swapaxes(R[:-1], -1, -2) @ R[1:]) / h if n > 1 else np.zeros(0)
    return RateSeries(float(t[0]), h, np.asarray(w, dtype=np.float64))


def _masked_ncc(a: FloatArray, b: FloatArray, lags: np.ndarray) -> tuple[FloatArray, FloatArray]:
    """NCC of a[n] with b[n - j] over their overlap for each lag j (masked sums by FFT); and the overlap counts."""
    n = len(a) + len(b)
    size = 1 << int(np.ceil(np.log2(max(n, 2))))
    fa = np.fft.rfft
    ones_a, ones_b = np.ones_like(a), np.ones_like(b)

    def corr(x: FloatArray, y: FloatArray) -> FloatArray:  # c[j] = sum_n x[n] y[n - j], j = -(len(b)-1) .. len(a)-1
        c = np.fft.irfft(fa(x, size) * np.conj(fa(y, size)), size)
        return np.concatenate([c[-(len(y) - 1):], c[:len(x)]]) if len(y) > 1 else c[:len(x)]

    idx = lags + len(b) - 1
    cnt = np.rint(corr(ones_a, ones_b))[idx]
    sa, sb = corr(a, ones_b)[idx], corr(ones_a, b)[idx]
    saa, sbb = corr(a * a, ones_b)[idx], corr(ones_a, b * b)[idx]
    sab = corr(a, b)[idx]
    with np.errstate(divide="ignore", invalid="ignore"):
        m = np.maximum(cnt, 1.0)
        cov = sab - sa * sb / m
        va = saa - sa * sa / m
        vb = sbb - sb * sb / m
        ncc = np.where((cnt >= MIN_SAMPLES) & (va > 0) & (vb > 0), cov / np.sqrt(va * vb), -np.inf)
    return ncc, cnt


def estimate_time_offset(ref: Trajectory, est: Trajectory, max_lag: float = MAX_LAG_S, window: float = WINDOW_S) -> TimeOffset:
    """The offset [s] to add to ``est``'s stamps so its angular rates match ``ref``'s (see module).

    ``max_lag`` [s]: the offsets searched, -max_lag .. max_lag; ``window`` [s]: the shortest span
    the angular rates are taken over (the slower trajectory's step if longer).

    Raises:
        EvalInputError: too short an overlap, too little rotation, or no clear correlation peak.
    """
    h = max(median_step(ref), median_step(est), window)
    if not np.isfinite(h):
        raise EvalInputError("the time offset needs at least two distinct stamps in each trajectory")
    g, e = rate_series(ref, h), rate_series(est, h)
    if len(g.w) < MIN_SAMPLES or len(e.w) < MIN_SAMPLES:
        raise EvalInputError(f"too few samples to estimate the time offset at {1 / h:.3g} Hz"
                             f" (need {MIN_SAMPLES} angular rates in each trajectory)")
    if float(np.std(g.w)) < MIN_RATE_STD:
        raise EvalInputError(f"too little rotation to estimate the time offset: the ground truth's angular rate"
                             f" varies by {np.std(g.w):.3g} rad/s (std) < {MIN_RATE_STD:g}", "ref",
                             hint="give {t_offset} in seconds")

    # ref sample n (time g.t0 + (n + 1/2) h) pairs with est sample n - j: tau = base + j h
    base = g.t0 - e.t0
    j_lo = max(int(np.ceil((-max_lag - base) / h)), -(len(e.w) - 1))
    j_hi = min(int(np.floor((max_lag - base) / h)), len(g.w) - 1)
    if j_hi - j_lo < 2:
        raise EvalInputError(f"the trajectories do not overlap within +-{max_lag:g} s of any offset:"
                             " cannot estimate the time offset")
    lags = np.arange(j_lo, j_hi + 1)
    ncc, cnt = _masked_ncc(g.w, e.w, lags)
    k = int(np.argmax(ncc))
    if not np.isfinite(ncc[k]) or cnt[k] * h < MIN_OVERLAP_S:
        raise EvalInputError(f"the trajectories overlap for less than {MIN_OVERLAP_S:g} s within"
                             f" +-{max_lag:g} s of any offset: too short to estimate the time offset")
    if k == 0 or k == len(lags) - 1:
        raise EvalInputError(f"the angular rates correlate best at the edge of the +-{max_lag:g} s lag window:"
                             " the time offset may lie outside it", hint="give {t_offset} in seconds")
    if ncc[k] < MIN_PEAK_NCC:
        raise EvalInputError(f"the angular rates of the two trajectories do not correlate (peak {ncc[k]:.2f}"
                             f" < {MIN_PEAK_NCC:g}): cannot estimate the time offset", hint="give {t_offset} in seconds")
    y0, y1, y2 = ncc[k - 1], ncc[k], ncc[k + 1]
    den = y0 - 2.0 * y1 + y2
    frac = 0.5 * (y0 - y2) / den if np.isfinite(den) and den < 0 else 0.0
    tau0 = float(base + (lags[k] + frac) * h)
    return _refine(ref, est, tau0, h, float(ncc[k]))


def _native_rates(traj: Trajectory, h: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Mid-times [s], spans [s] and angular-rate magnitudes [rad/s] between the samples k and
    k + s of ``traj`` for every k (s = h / its median step, rounded: windows overlap but share no
    end sample, so white orientation noise leaves neighbouring rates uncorrelated), spans
    0.5 h .. 1.5 h only (gaps and repeated stamps left out)."""
    t, first = np.unique(traj.t, return_index=True)
    R = traj.R_W_X[first]
    stride = max(1, round(h / median_step(traj)))
    k = np.arange(0, max(len(t) - stride, 0))
    dt = t[k + stride] - t[k]
    keep = (dt >= 0.5 * h) & (dt <= 1.5 * h)
    k, dt = k[keep], dt[keep]
    w = rotation_angle(np.swapaxes(R[k], -1, -2) @ R[k + stride]) / dt
    return 0.5 * (t[k] + t[k + stride]), dt, w


def _rates_at(t: FloatArray, T: FloatArray, mid: FloatArray, span: FloatArray) -> FloatArray:
    """Angular-rate magnitudes [rad/s] of the poses ``T`` at stamps ``t`` over [mid - span/2, mid + span/2] (slerp)."""
    A, _ = interpolate_poses(t, T, mid - 0.5 * span, np.inf)
    B, _ = interpolate_poses(t, T, mid + 0.5 * span, np.inf)
    return np.asarray(rotation_angle(np.swapaxes(A[:, :3, :3], -1, -2) @ B[:, :3, :3]) / span, dtype=np.float64)


def _smoothed(T: FloatArray, m: int) -> FloatArray:
    """Poses (n, 4, 4) with each orientation replaced by the tangent-space mean of its 2m + 1
    neighbours (fewer at the ends): symmetric in time, so it blurs noise without a delay."""
    if m < 1 or len(T) < 3:
        return T
    R = T[:, :3, :3]
    n = len(R)
    acc = np.zeros((n, 3))
    cnt = np.zeros(n)
    for j in range(-m, m + 1):
        lo, hi = max(0, -j), min(n, n - j)
        acc[lo:hi] += so3_log(np.swapaxes(R[lo:hi], -1, -2) @ R[lo + j:hi + j])
        cnt[lo:hi] += 1.0
    out = T.copy()
    out[:, :3, :3] = R @ so3_exp(acc / cnt[:, None])
    return out


def _refine(ref: Trajectory, est: Trajectory, tau0: float, h: float, ncc: float) -> TimeOffset:
    """The SSD parabola within one step of ``tau0``, then within a quarter step of its vertex,
    and the curvature std (module steps 3-4).

    The slower trajectory keeps its own samples; the faster is slerp-resampled over the same spans
    at the shifted times, so only the faster one is interpolated."""
    est_slow = median_step(est) >= median_step(ref)
    slow, fast, sign = (est, ref, 1.0) if est_slow else (ref, est, -1.0)
    mid, span, y = _native_rates(slow, h)
    ft, first = np.unique(fast.t, return_index=True)
    # the faster one's orientations averaged over about one step of the slower: interpolating
    # raw noisy samples at the shifted times makes the cost ripple with the sampling phase
    fT = _smoothed(fast.T_W_X[first], round(median_step(slow) / median_step(fast)) if len(ft) > 1 else 0)
    bracket = sign * np.array([[tau0 - h], [tau0 + h]])
    inside = (mid - 0.5 * span + bracket >= ft[0]).all(axis=0) & (mid + 0.5 * span + bracket <= ft[-1]).all(axis=0)
    mid, span, y = mid[inside], span[inside], y[inside]
    if len(y) < MIN_SAMPLES or mid[-1] - mid[0] < MIN_OVERLAP_S:
        raise EvalInputError(f"the trajectories overlap for less than {MIN_OVERLAP_S:g} s:"
                             " too short to estimate the time offset")

    def residuals(tau: float) -> FloatArray:
        return y - _rates_at(ft, fT, mid + sign * tau, span)

    def vertex(centre: float, half: float) -> tuple[float, float]:
        taus = centre + np.linspace(-half, half, _N_TAUS)
        cost = np.array([float(r @ r) for r in map(residuals, taus)])  # one vectorised pass per offset
        c2, c1, _ = np.polyfit(taus - centre, cost, 2)  # least squares: robust to the ripple of interpolated noise
        if not c2 > 0:
            return float(taus[np.argmin(cost)]), 0.0
        return centre + float(np.clip(-c1 / (2.0 * c2), -0.75 * half, 0.75 * half)), 2.0 * float(c2)

    # a grid search over +-h of the coarse peak (the averaged orientations leave S smooth), then
    # the parabola within a quarter step of its best sample
    taus = tau0 + np.linspace(-h, h, _N_TAUS)
    cost = np.array([float(r @ r) for r in map(residuals, taus)])
    k = int(np.argmin(cost))
    if k in (0, _N_TAUS - 1):
        raise EvalInputError("the time offset is not determined: the angular-rate differences have no minimum within"
                             f" one rate window ({h * 1e3:.0f} ms) of the correlation peak ({tau0 * 1e3:+.1f} ms)",
                             hint="give {t_offset} in seconds")
    tau, curv = vertex(float(taus[k]), 0.25 * h)
    r = residuals(tau)
    n = len(r)
    sigma2 = float(r @ r) / max(n - 1, 1)
    if not curv > 0:
        raise EvalInputError("the time offset is not determined: the angular-rate differences have no minimum near"
                             f" the correlation peak ({tau * 1e3:+.1f} ms; too little rotation over the overlap)",
                             hint="give {t_offset} in seconds")
    std = float(np.sqrt(2.0 * sigma2 / curv * correlation_time(r)))
    if std > MAX_STD_STEPS * h:
        raise EvalInputError(f"the time offset is not determined: {tau * 1e3:+.1f} ms +- {std * 1e3:.1f} ms, more than"
                             f" {MAX_STD_STEPS:g} of the {h * 1e3:.0f} ms rate window (too little rotation over the overlap)",
                             hint="give {t_offset} in seconds")
    return TimeOffset(float(tau), std, METHOD, ncc)


def correlation_time(r: FloatArray) -> float:
    """Integrated autocorrelation time of the residuals ``r`` (>= 1): 1 + 2 sum of the
    autocorrelations up to the first one at or below zero. n samples count as n / tau
    independent ones (neighbouring rate windows and the averaged orientations correlate them)."""
    r = np.asarray(r, np.float64) - np.mean(r)
    n = len(r)
    if n < 3 or not np.any(r):
        return 1.0
    f = np.fft.rfft(r, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n]
    acf = acf / acf[0]
    stop = np.flatnonzero(acf[1:] <= 0.0)
    m = int(stop[0]) + 1 if stop.size else n
    return float(max(1.0, 1.0 + 2.0 * np.sum(acf[1:m])))


__all__ = ["MAX_LAG_S", "METHOD", "MIN_RATE_STD", "RateSeries", "TimeOffset", "estimate_time_offset", "rate_series"]
