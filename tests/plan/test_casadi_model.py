"""The casadi form of the vehicle model (the MPC's dynamics) against the numpy RK4 of mavtool.vehicle."""

from __future__ import annotations

import numpy as np

from mavtool.plan.casadi_model import casadi_functions
from mavtool.vehicle.dynamics import f_continuous, rk4_step
from mavtool.vehicle.params import BebopParams

#: not the defaults: the casadi functions must use the model they are given
P = BebopParams(k_vz=1.1, tau_phi=0.3, tau_theta=0.28, a_x=0.25, a_y=0.1)


def test_casadi_matches_numpy() -> None:
    f, F, J = casadi_functions(P, 0.06)
    rng = np.random.default_rng(0)
    x = rng.normal(size=9) * 0.3
    u = rng.normal(size=4) * 0.2
    assert np.allclose(np.asarray(f(x, u)).ravel(), f_continuous(x, u, P), atol=1e-12)
    assert np.allclose(np.asarray(F(x, u)).ravel(), rk4_step(x, u, 0.06, P), atol=1e-12)
    eps = 1e-6
    num = np.stack([(rk4_step(x + eps * e, u, 0.06, P) - rk4_step(x - eps * e, u, 0.06, P)) / (2 * eps) for e in np.eye(9)], axis=1)
    assert np.allclose(np.asarray(J(x, u)), num, atol=1e-6)
