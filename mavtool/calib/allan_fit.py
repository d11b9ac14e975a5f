"""Reading IMU noise parameters off an Allan deviation curve (thesis App. A-1, IEEE Std 952).

For one axis with ADEV ``sigma(tau)`` (unit u of the samples, tau in s):

- white noise density N [u/sqrt(Hz)]: a line of fixed slope -1/2, ``sigma = N / sqrt(tau)``,
  fitted where the local slope really is near -1/2, read at tau = 1 s;
- random walk K [u/s/sqrt(Hz)] (= u sqrt(Hz); Table A-1: m/s^3/sqrt(Hz), rad/s^2/sqrt(Hz)): a line of slope +1/2,
  ``sigma = K sqrt(tau / 3)``, fitted where the local slope is near +1/2, read at tau = 3 s;
  when no such region exists, K is None and the log length that would be needed is estimated;
- bias instability B [u] = min sigma / 0.664 (flicker floor), reported on its own, never as K.

Local slope: least-squares slope of ln sigma against ln tau over a window of
``slope_window_decades`` centred on each point, weighted by the points' edf (count-weighted).
A fit region is the contiguous run of points whose local slope is within ``slope_tol`` of the
target that carries the largest total edf. The fixed-slope line is the edf-weighted mean of
``ln sigma - slope ln tau`` over the region; while an end point of the region lies more than
``trim_sigma`` of its own confidence half-width off the line, that end is dropped and the line
refitted (low-pass filtered or interpolated samples depress the shortest taus; white noise
lifts the short end of the random-walk region).

Uncertainty (relative, ~1 sigma): ADEV points at neighbouring taus share the same data and are
strongly correlated, so averaging them does not shrink the error like 1/sqrt(k). We report the
smallest 68.3 % confidence half-width (in ln) of a single point in the region, combined in
quadrature with the weighted residual scatter of the points about the line, times the value.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from mavtool.calib.allan_ci import AdevInterval
from mavtool.params import Params, params_from_mapping

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FitParams(Params):
    """Parameters of the curve reading (thesis / IEEE 952 defaults).

    white_read_tau_s, rw_read_tau_s: averaging times [s] at which the -1/2 and +1/2 lines are
    read (1 s and 3 s by IEEE Std 952); slope_tol: how far a local slope may be from -1/2 or
    +1/2 and still belong to that region (below 0.5, so that no point can belong to both);
    slope_window_decades: width of the local-slope window [decades of tau]; min_fit_points:
    fewest curve points a line is fitted to; trim_sigma: an end point further than this many
    of its own confidence half-widths off the line is trimmed; bias_instability_factor: ratio
    of the flicker floor of the ADEV to B (0.664 = sqrt(2 ln 2 / pi); 1 reports the minimum).
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "white_read_tau_s": "> 0",
        "rw_read_tau_s": "> 0",
        "slope_tol": "(0, 0.5)",
        "slope_window_decades": "> 0",
        "min_fit_points": ">= 1",
        "trim_sigma": "> 0",
        "bias_instability_factor": "(0, 1]",
    }

    white_read_tau_s: float = 1.0
    rw_read_tau_s: float = 3.0
    slope_tol: float = 0.1
    slope_window_decades: float = 0.5
    min_fit_points: int = 3
    trim_sigma: float = 3.0
    bias_instability_factor: float = 0.664

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FitParams:
        return params_from_mapping(cls, d)


@dataclass(frozen=True)
class LineFit:
    """A fixed-slope line sigma = value * (tau / read_tau)^slope fitted on [tau_lo, tau_hi]."""

    slope: float
    value: float
    uncertainty: float
    read_tau_s: float
    tau_lo_s: float
    tau_hi_s: float
    n_points: int

    def at(self, tau: FloatArray) -> FloatArray:
        """The line's sigma at ``tau`` [s]."""
        return self.value * (np.asarray(tau, dtype=np.float64) / self.read_tau_s) ** self.slope

    @property
    def extrapolated(self) -> bool:
        """True when the read point lies outside the fitted tau range."""
        return not (self.tau_lo_s <= self.read_tau_s <= self.tau_hi_s)


@dataclass(frozen=True)
class BiasInstability:
    """B = min ADEV / 0.664 at tau_s; ``at_end`` when the minimum is the longest tau (an upper bound)."""

    value: float
    uncertainty: float
    tau_s: float
    min_adev: float
    at_end: bool


@dataclass(frozen=True)
class AxisReading:
    """Everything read off one axis' curve."""

    local_slope: FloatArray
    white: LineFit | None
    random_walk: LineFit | None
    random_walk_needed_log_s: float | None
    random_walk_note: str | None
    bias_instability: BiasInstability


def local_slopes(taus: FloatArray, adev: FloatArray, weights: FloatArray, window_decades: float) -> FloatArray:
    """Weighted least-squares d ln(sigma) / d ln(tau) around each point (window in decades)."""
    lt = np.log10(taus)
    ls = np.log(adev)
    lx = np.log(taus)
    inside = np.abs(lt[:, None] - lt[None, :]) <= 0.5 * window_decades + 1e-12
    w = np.where(inside, weights[None, :], 0.0)
    sw = w.sum(axis=1)
    mx = (w * lx[None, :]).sum(axis=1) / sw
    my = (w * ls[None, :]).sum(axis=1) / sw
    dx = lx[None, :] - mx[:, None]
    sxx = (w * dx**2).sum(axis=1)
    sxy = (w * dx * (ls[None, :] - my[:, None])).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = sxy / sxx
    # windows with a single point (the ends of very short curves): one-sided difference
    fallback = np.gradient(ls, lx) if taus.size >= 2 else np.zeros_like(ls)
    return np.where(np.isfinite(slope) & (sxx > 0), slope, fallback)


def _best_run(mask: NDArray[np.bool_], weights: FloatArray) -> tuple[int, int] | None:
    """[start, stop) of the contiguous True run of ``mask`` with the largest total weight."""
    if not mask.any():
        return None
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    cw = np.concatenate([[0.0], np.cumsum(weights)])
    totals = cw[stops] - cw[starts]
    k = int(np.argmax(totals))
    return int(starts[k]), int(stops[k])


def fit_fixed_slope(
    taus: FloatArray,
    adev: FloatArray,
    ci: AdevInterval,
    slopes: FloatArray,
    target: float,
    read_tau: float,
    params: FitParams,
) -> LineFit | None:
    """Fit sigma = c tau^target where the local slope is within tol of ``target``; None if no region."""
    weights = ci.edf
    run = _best_run(np.abs(slopes - target) <= params.slope_tol, weights)
    if run is None or run[1] - run[0] < params.min_fit_points:
        return None
    lo, hi = run
    base = np.log(adev) - target * np.log(taus)  # ln of the line's constant, point by point
    hw = ci.log_halfwidth
    while True:
        w = weights[lo:hi]
        log_c = float(np.sum(w * base[lo:hi]) / np.sum(w))
        if hi - lo <= params.min_fit_points:
            break
        # trim an end that does not follow the line within trim_sigma of its own interval
        # (e.g. filtered or interpolated samples depress the shortest taus)
        r_lo = abs(base[lo] - log_c) / hw[lo]
        r_hi = abs(base[hi - 1] - log_c) / hw[hi - 1]
        if max(r_lo, r_hi) <= params.trim_sigma:
            break
        if r_lo >= r_hi:
            lo += 1
        else:
            hi -= 1
    sl = slice(lo, hi)
    w = weights[sl]
    resid_base = base[sl]
    scatter = float(np.sqrt(np.sum(w * (resid_base - log_c) ** 2) / np.sum(w)))
    point_err = float(np.min(ci.log_halfwidth[sl]))
    value = float(np.exp(log_c) * read_tau**target)
    rel = float(np.hypot(point_err, scatter))
    return LineFit(
        slope=target,
        value=value,
        uncertainty=value * rel,
        read_tau_s=read_tau,
        tau_lo_s=float(taus[sl][0]),
        tau_hi_s=float(taus[sl][-1]),
        n_points=int(hi - lo),
    )


def bias_instability(taus: FloatArray, adev: FloatArray, ci: AdevInterval, factor: float) -> BiasInstability:
    """B = min sigma / factor (0.664 for flicker noise), its uncertainty from that point's interval."""
    i = int(np.argmin(adev))
    b = float(adev[i] / factor)
    return BiasInstability(
        value=b,
        uncertainty=b * float(ci.log_halfwidth[i]),
        tau_s=float(taus[i]),
        min_adev=float(adev[i]),
        at_end=i == taus.size - 1,
    )


def needed_log_for_random_walk(taus: FloatArray, adev: FloatArray, max_tau_fraction: float) -> float:
    """A lower bound of the record length [s] that would show a +1/2 region.

    Any random walk must lie below the curve, so K <= K_max = min sigma sqrt(3 / tau). Its line
    dominates the other noises (slope >= ~0.4) once it is 3x the curve minimum, i.e. from
    tau_start = 3 (3 sigma_min / K_max)^2; half a decade of it up to ``max_tau_fraction`` of the
    record needs T = sqrt(10) tau_start / max_tau_fraction; never less than the record analysed.
    """
    k_max = float(np.min(adev * np.sqrt(3.0 / taus)))
    sigma_min = float(np.min(adev))
    tau_start = 3.0 * (3.0 * sigma_min / k_max) ** 2
    record = float(taus[-1] / max_tau_fraction)  # the record did not show it: at least its length
    return max(float(np.sqrt(10.0) * tau_start / max_tau_fraction), record)


def read_axis(
    taus: FloatArray, adev: FloatArray, ci: AdevInterval, params: FitParams, max_tau_fraction: float
) -> AxisReading:
    """Read N, K and B off one axis' ADEV curve (see the module docstring)."""
    slopes = local_slopes(taus, adev, ci.edf, params.slope_window_decades)
    white = fit_fixed_slope(taus, adev, ci, slopes, -0.5, params.white_read_tau_s, params)
    rw = fit_fixed_slope(taus, adev, ci, slopes, 0.5, params.rw_read_tau_s, params)
    needed: float | None = None
    note: str | None = None
    if rw is None:
        needed = needed_log_for_random_walk(taus, adev, max_tau_fraction)
        note = (
            f"no +1/2 slope region up to tau = {taus[-1]:.4g} s: random walk not identifiable; "
            f"a log of at least {needed:.4g} s ({needed / 3600.0:.3g} h) would be needed"
        )
    return AxisReading(
        local_slope=slopes,
        white=white,
        random_walk=rw,
        random_walk_needed_log_s=needed,
        random_walk_note=note,
        bias_instability=bias_instability(taus, adev, ci, params.bias_instability_factor),
    )
