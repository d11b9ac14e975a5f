"""The Bebop 2 model as casadi functions for the MPC: the right-hand side of
:mod:`mavtool.vehicle.dynamics` on symbols, its RK4 step over the MPC step and its Jacobian."""

from __future__ import annotations

from typing import Any

from mavtool.vehicle.dynamics import NU, NX, rhs_components
from mavtool.vehicle.params import BebopParams


def casadi_functions(p: BebopParams, dt: float) -> tuple[Any, Any, Any]:
    """casadi Functions ``f(x, u) -> dx/dt``, ``F(x, u) -> x+`` (RK4 over ``dt`` s) and ``dF/dx``."""
    import casadi as ca

    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    rhs = ca.vertcat(*rhs_components([x[i] for i in range(NX)], [u[i] for i in range(NU)], p, ca.sin, ca.cos, ca.tan))
    f = ca.Function("f", [x, u], [rhs])
    k1 = f(x, u)
    k2 = f(x + 0.5 * dt * k1, u)
    k3 = f(x + 0.5 * dt * k2, u)
    k4 = f(x + dt * k3, u)
    x_next = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    F = ca.Function("F", [x, u], [x_next])
    J = ca.Function("dFdx", [x, u], [ca.jacobian(x_next, x)])
    return f, F, J
