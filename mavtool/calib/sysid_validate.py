"""Validation of a fitted first-order channel (docs/methods.md §2.5): R^2 and RMSE of the model
with its delay, simulated from the measured start of each window, against the measurement.

Both the measurement and the prediction (levels, or interval means for the rates) pass through
the same smoothing spline (``cutoff_hz``) before they are compared, so that the mocap noise
of differentiated positions does not count as model error and both sides see one filter.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mavtool.calib.sysid_delay import Segment, simulate
from mavtool.calib.sysid_fit import smooth
from mavtool.geometry import FloatArray

#: fewest samples of a window for the smoothing spline (shorter windows are compared raw)
MIN_SMOOTH = 8
#: gap (s) between consecutive windows in the traces
TRACE_GAP_S = 0.5


@dataclass(frozen=True)
class ChannelValidation:
    """Metrics and the traces (windows end to end, NaN between them)."""

    r2: float
    rmse: float
    n: int
    t: FloatArray
    measured: FloatArray
    predicted: FloatArray


def validate_channel(segs: Sequence[Segment], K: float, tau: float, delay: float, dt: float, cutoff_hz: float) -> ChannelValidation:
    """R^2 (1 - SSE / SST over all windows) and RMSE of the model (K, tau, delay) on ``segs``."""
    ms, ps, ts = [], [], []
    offset = 0.0
    for s in segs:  # windows, not samples
        pred = simulate(s, K, tau, delay, dt)
        tm = 0.5 * (s.t_lo + s.t_hi)
        meas = s.y
        if len(tm) >= MIN_SMOOTH:
            meas, pred = smooth(tm, meas, cutoff_hz)[0], smooth(tm, pred, cutoff_hz)[0]
        ms.append(meas)
        ps.append(pred)
        ts.append(tm - tm[0] + offset)
        offset = float(ts[-1][-1]) + TRACE_GAP_S
    m = np.concatenate(ms)
    p = np.concatenate(ps)
    e = p - m
    ss = float(np.sum((m - m.mean()) ** 2))
    r2 = 1.0 - float(e @ e) / ss if ss > 0 else float("nan")
    nan = np.array([np.nan])

    def joined(parts: list[FloatArray]) -> FloatArray:
        out: list[FloatArray] = []
        for i, x in enumerate(parts):
            out.extend([nan, x] if i else [x])
        return np.concatenate(out)

    return ChannelValidation(r2, float(np.sqrt(np.mean(e**2))), len(m), joined(ts), joined(ms), joined(ps))
