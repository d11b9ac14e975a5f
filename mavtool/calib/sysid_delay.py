"""First-order loops with an input delay, fitted jointly over windows of several logs
(docs/methods.md §2.5).

Model of one channel (vz, phi, theta or the yaw rate wz): ``tau y'(t) = K u(t - d) - y(t)``
with ``u`` the held command (:mod:`mavtool.calib.sysid_windows`), gain K, time constant tau
(s) and input delay d (s).

- Simulation of a window ``[t0, t1]``: on a uniform grid of step ``dt`` from the measured
  initial value ``y0``; the input of each cell is the exact mean of the delayed piecewise-constant
  command over the cell (from its running integral), so that d is a continuous parameter, and
  the cell is advanced by the exact zero-order-hold step ``y+ = a y + (1 - a) K u``,
  ``a = exp(-dt / tau)`` (``scipy.signal.lfilter``).
- Measurements: a *level* (phi, theta: the attitude at the mocap stamps) is compared with the
  simulated y at those stamps; a *rate* (vz, wz: derived from positions / yaw) is the difference
  quotient of consecutive raw samples, compared with the mean of the simulated y over the same
  interval (the difference of its running integral, exact per cell), so no smoothing enters the fit.
- Fit: output-error least squares in (K, tau, d). A grid over (d, tau) with K in closed form
  (the output is affine in K, simulated with a step of ``START_DT_S``) gives the start; ``scipy.optimize.least_squares`` refines it
  within ``tau`` in ``TAU_BOUNDS`` and ``d`` in ``[0, max_delay]``. Because the delay is its own
  parameter, the latency is not absorbed into tau.
- 95 % intervals from the Jacobian and the residual variance, widened by the residuals'
  integrated autocorrelation (:func:`mavtool.calib.sysid_fit.ci_from_jacobian`).

Units: s and the channel's units (m/s, rad, rad/s).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mavtool.calib.sysid_fit import TAU_BOUNDS, ChannelFit, ci_from_jacobian
from mavtool.calib.sysid_windows import HeldInput
from mavtool.geometry import FloatArray

#: the start grid of the fit: delays every DELAY_STEP_S up to the bound, time constants (s)
DELAY_STEP_S = 0.02
TAU_START = np.geomspace(0.02, 3.0, 16)
#: simulation step of the start grid (s; the cell means keep it exact for piecewise-constant commands)
START_DT_S = 0.005


@dataclass(frozen=True)
class Segment:
    """One window of one channel in one log.

    ``inp``: the channel's held command; ``t0``, ``t1``: the window (s); ``y0``: the output at
    ``t0``; ``t_lo``, ``t_hi`` (m,): per measurement the interval it averages over (equal for a
    level); ``y`` (m,): the measurements.
    """

    inp: HeldInput
    t0: float
    t1: float
    y0: float
    t_lo: FloatArray
    t_hi: FloatArray
    y: FloatArray

    @property
    def rate(self) -> bool:
        return bool(np.any(self.t_hi > self.t_lo))


def _grid(seg: Segment, dt: float) -> FloatArray:
    n = max(int(np.ceil((seg.t1 - seg.t0) / dt)), 1)
    return np.asarray(seg.t0 + dt * np.arange(n + 1), dtype=np.float64)


def _sample(seg: Segment, grid: FloatArray, y: FloatArray, Y: FloatArray) -> FloatArray:
    """The simulated grid output ``y`` (running integral ``Y``) as the segment measures it (levels or interval means)."""
    if not seg.rate:
        return np.interp(seg.t_lo, grid, y)
    return (np.interp(seg.t_hi, grid, Y) - np.interp(seg.t_lo, grid, Y)) / (seg.t_hi - seg.t_lo)


def _parts(seg: Segment, grid: FloatArray, tau: float, delay: float) -> tuple[FloatArray, FloatArray]:
    """(free response to y0, response to the input with K = 1) as measured by the segment."""
    from scipy.signal import lfilter

    dt = grid[1] - grid[0]
    a = np.exp(-dt / tau)
    u = seg.inp.cell_means(grid, delay)
    unit = np.empty(len(grid))
    unit[0] = 0.0
    unit[1:] = lfilter([1 - a], [1.0, -a], u)
    free = seg.y0 * np.exp(-(grid - grid[0]) / tau)
    if not seg.rate:
        return _sample(seg, grid, free, free), _sample(seg, grid, unit, unit)
    # exact integrals over each cell: free y0 tau (1 - e^(-t/tau)); driven u dt + (y_i - u) tau (1 - a)
    F = seg.y0 * tau * (1.0 - np.exp(-(grid - grid[0]) / tau))
    U = np.concatenate([[0.0], np.cumsum(u * dt + (unit[:-1] - u) * tau * (1 - a))])
    return _sample(seg, grid, free, F), _sample(seg, grid, unit, U)


def simulate(seg: Segment, K: float, tau: float, delay: float, dt: float) -> FloatArray:
    """The model's prediction of the segment's measurements."""
    f, h = _parts(seg, _grid(seg, dt), tau, delay)
    return f + K * h


def residuals(segs: Sequence[Segment], th: FloatArray, dt: float) -> FloatArray:
    """Prediction minus measurement over all segments for (K, tau, d) = ``th``."""
    grids = [_grid(s, dt) for s in segs]
    out = []
    for s, g in zip(segs, grids, strict=True):
        f, h = _parts(s, g, float(th[1]), float(th[2]))
        out.append(f + th[0] * h - s.y)
    return np.concatenate(out)


def _start(segs: Sequence[Segment], dt: float, max_delay: float) -> FloatArray:
    """The (K, tau, d) of least squares over the start grid, K in closed form."""
    grids = [_grid(s, dt) for s in segs]
    y = np.concatenate([s.y for s in segs])
    best = (np.inf, np.array([1.0, 0.3, 0.0]))
    for d in np.arange(0.0, max_delay + 1e-12, DELAY_STEP_S):  # a few dozen delays x 16 time constants
        for tau in TAU_START:
            fh = [_parts(s, g, float(tau), float(d)) for s, g in zip(segs, grids, strict=True)]
            f = np.concatenate([p[0] for p in fh])
            h = np.concatenate([p[1] for p in fh])
            hh = float(h @ h)
            K = float(h @ (y - f)) / hh if hh > 0 else 0.0
            r = f + K * h - y
            sse = float(r @ r)
            if sse < best[0]:
                best = (sse, np.array([K, tau, d]))
    return best[1]


def fit_delayed(segs: Sequence[Segment], dt: float, max_delay: float) -> ChannelFit:
    """(K, tau, d) of one channel from its segments; ``dt`` the simulation step (s), ``max_delay`` (s) the delay's bound."""
    from scipy.optimize import least_squares

    x0 = _start(segs, max(dt, START_DT_S), max_delay)
    lo = np.array([-np.inf, TAU_BOUNDS[0], 0.0])
    hi = np.array([np.inf, TAU_BOUNDS[1], max_delay])
    x0 = np.clip(x0, lo + 1e-12 * (hi - lo).clip(max=1.0), hi)
    sol = least_squares(lambda th: residuals(segs, th, dt), x0, bounds=(lo, hi), x_scale=[1.0, 0.1, 0.01], diff_step=1e-6)
    return ci_from_jacobian(sol.x, sol.jac, sol.fun)
