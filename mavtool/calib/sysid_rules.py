"""Identifiability of the fitted parameters (docs/methods.md §2.5): which values the data determine.

A parameter is *not identified*, with one reason, when
- its channel is excited in no log (``NO_EXCITATION``);
- a time constant lies at its fit bound (within ``AT_BOUND``, relative) (:data:`~mavtool.calib.sysid_fit.TAU_BOUNDS`), or a
  delay at its upper bound;
- its 95 % CI half-width exceeds its magnitude (it cannot be told from 0); for a delay the
  magnitude is floored at ``delay_resolution`` s, since a delay of 0 known to a few ms is
  an identified value.
Names: Table A-3's (K_vz, tau_vz, ..., A_x, A_y), the yaw-rate loop's K_wz, tau_wz and the
delays delay_vz, delay_phi, delay_theta, delay_wz.
"""

from __future__ import annotations

from collections.abc import Mapping

from mavtool.calib.sysid_fit import TAU_BOUNDS

NO_EXCITATION = "no excitation in any log"
#: relative distance from a bound within which a value lies at it (the solver stays strictly inside)
AT_BOUND = 0.02


def not_identified(name: str, value: float, ci: float, max_delay: float = 1.0, delay_resolution: float = 0.0) -> str | None:
    """The reason ``name`` = ``value`` +- ``ci`` (95 %) is not identified, or None when it is."""
    lo, hi = TAU_BOUNDS
    if name.startswith("tau_") and (value <= lo * (1 + AT_BOUND) or value >= hi * (1 - AT_BOUND)):
        return f"time constant at its fit bound ({value:.4g} s; the bound of the fit is {lo:g}-{hi:g} s)"
    if name.startswith("delay_"):
        if value >= max_delay * (1 - AT_BOUND):
            return f"delay at its fit bound ({value:.4g} s = max_delay_s)"
        scale = max(abs(value), delay_resolution)
        if not ci <= scale:
            return f"95 % CI half-width {ci:.3g} s exceeds max(|value|, delay_resolution_s) = {scale:.3g} s"
        return None
    if not ci < abs(value):
        return f"95 % CI half-width {ci:.3g} exceeds |value| {abs(value):.3g}: the logs excite it too little to tell it from 0"
    return None


def reasons_for(values: Mapping[str, float], ci: Mapping[str, float], max_delay: float = 1.0,
                delay_resolution: float = 0.0) -> dict[str, str]:
    """{name: reason} of the values that are not identified (in the order of ``values``)."""
    out = {}
    for k, v in values.items():
        r = not_identified(k, float(v), float(ci[k]), max_delay, delay_resolution)
        if r is not None:
            out[k] = r
    return out
