"""Parameters of the Bebop 2 model (Table A-3), its Table A-3 names, its input limits and
the RK4 step it admits.

Units: metres, seconds, radians (degrees only where a name says ``_deg``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from mavtool.errors import ParamError
from mavtool.params import Params

#: the stability interval of classical RK4 on the negative real axis is (-RK4_STABLE, 0):
#: the root of 1 + z + z^2/2 + z^3/6 + z^4/24 = 1 (|R(z)| < 1 inside)
RK4_STABLE = 2.785293563

#: Table A-3 names -> :class:`BebopParams` field names, in the table's order
TABLE_A3: Mapping[str, str] = {
    "K_vz": "k_vz", "K_phi": "k_phi", "K_theta": "k_theta",
    "tau_vz": "tau_vz", "tau_phi": "tau_phi", "tau_theta": "tau_theta",
    "A_x": "a_x", "A_y": "a_y",
}


@dataclass(frozen=True)
class BebopParams(Params):
    """Bebop 2 dynamics parameters (Table A-3) and gravity.

    Attributes:
        k_vz, k_phi, k_theta: static gains of the vertical-speed, roll and pitch loops (-, > 0).
        tau_vz, tau_phi, tau_theta: their first-order time constants (s, > 0).
        a_x, a_y: linear drag coefficients in the yaw-aligned frame (1/s, >= 0).
        delay_vz, delay_phi, delay_theta, delay_wz: input delay of each channel (s, >= 0): the
            command sent at t acts from t + delay on (0: the thesis's model, no delay).
        g: gravity (m/s^2, > 0).
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "k_vz": "> 0", "k_phi": "> 0", "k_theta": "> 0",
        "tau_vz": "> 0", "tau_phi": "> 0", "tau_theta": "> 0",
        "a_x": ">= 0", "a_y": ">= 0",
        "delay_vz": "[0, 1]", "delay_phi": "[0, 1]", "delay_theta": "[0, 1]", "delay_wz": "[0, 1]",
        "g": "> 0",
    }

    k_vz: float = 1.2270
    k_phi: float = 1.0181
    k_theta: float = 1.0167
    tau_vz: float = 0.3367
    tau_phi: float = 0.2386
    tau_theta: float = 0.2386
    a_x: float = 0.1840
    a_y: float = 0.2007
    delay_vz: float = 0.0
    delay_phi: float = 0.0
    delay_theta: float = 0.0
    delay_wz: float = 0.0
    g: float = 9.81

    def fastest_rate(self) -> tuple[str, float]:
        """The largest decay rate of the model's linear parts (1/s) and the field that sets it:
        1/tau of the three first-order loops and the drag coefficients."""
        rates = {"tau_vz": 1.0 / self.tau_vz, "tau_phi": 1.0 / self.tau_phi, "tau_theta": 1.0 / self.tau_theta,
                 "a_x": self.a_x, "a_y": self.a_y}
        name = max(rates, key=lambda k: rates[k])
        return name, rates[name]

    def table_a3(self) -> dict[str, float]:
        """The eight identified values under their Table A-3 names (in the table's order)."""
        return {name: float(getattr(self, f)) for name, f in TABLE_A3.items()}

    @classmethod
    def from_table_a3(cls, values: Mapping[str, float], g: float = 9.81) -> BebopParams:
        """From the eight values under their Table A-3 names (ParamError for a value the model does not take)."""
        return cls(**{TABLE_A3[name]: float(v) for name, v in values.items()}, g=g)


def table_a3_name(field_name: str) -> str:
    """The Table A-3 name of a :class:`BebopParams` field (KeyError for ``g`` and unknown names)."""
    return next(name for name, f in TABLE_A3.items() if f == field_name)


@dataclass(frozen=True)
class InputLimits:
    """What a normalised bebop_autonomy command of 1 means, and the bounds the planner keeps to:
    tilt (deg) on roll and pitch, vertical speed (m/s), yaw rate (deg/s).

    The defaults are those of the public CC-MPC code (docs/methods.md §6): tilt 12 deg, |vz| 1 m/s,
    yaw rate 90 deg/s.
    """

    max_tilt_deg: float = 12.0
    max_vz: float = 1.0
    max_yaw_rate_deg: float = 90.0

    @property
    def u_max(self) -> tuple[float, float, float, float]:
        """Input bounds (phi_d, theta_d [rad], vz_d [m/s], wz_d [rad/s])."""
        tilt = math.radians(self.max_tilt_deg)
        return (tilt, tilt, self.max_vz, math.radians(self.max_yaw_rate_deg))


#: the Bebop 2's limits with the driver settings the planner and the identification assume
BEBOP_LIMITS = InputLimits()


def check_rk4_step(model: BebopParams, h: float, key: str, value: Any = None, what: str = "the step") -> None:
    """ParamError on ``key`` unless an RK4 step of ``h`` seconds is stable for the model's fastest loop.

    A first-order loop ``dx/dt = -x / tau`` under RK4 with step h decays only while
    ``h / tau < RK4_STABLE``; beyond, the integration grows without bound and the solver
    spins on NaN.
    """
    name, rate = model.fastest_rate()
    if not h * rate < RK4_STABLE:
        limit = RK4_STABLE / rate
        shown = getattr(model, name)
        raise ParamError(key, h if value is None else value,
                         f"{what} must be < {limit:.4g} s: RK4 diverges beyond for model.{name} = {shown:g}")
