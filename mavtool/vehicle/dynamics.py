"""Bebop 2 dynamics (App. A-4, Eq. A-6..A-10, Table A-3), its attitude convention and its RK4 discretisation.

State ``x = [p_W (3), v_W (3), phi, theta, psi]`` (m, m/s, rad) in the world frame W
(z up); input ``u = [phi_d, theta_d, vz_d, wz_d]`` (rad, rad, m/s, rad/s).

Sign conventions (body frame B is FLU: x forward, y left, z up):
- Attitude ``R_W_B = Rz(psi) Rx(phi) Ry(theta)`` (yaw, then roll, then pitch). With this
  order the thrust direction ``R_W_B e_z``, scaled so its vertical part balances gravity,
  is exactly the model's tilt acceleration below.
- Positive pitch ``theta`` tips the nose down and accelerates forward:
  ``a_fwd = g tan(theta) / cos(phi)``.
- Positive roll ``phi`` (right side down) accelerates to the right, i.e. along -y:
  ``a_left = -g tan(phi)``.
- ``psi`` is the heading of the body x axis from W's x axis, counter-clockwise.

Dynamics (drag acts in the yaw-aligned frame Y = Rz(psi)):
``v_Y = Rz(psi)^T v_W``; ``dv_W/dt[:2] = Rz(psi) ([a_fwd, a_left] - diag(A_x, A_y) v_Y[:2])``;
``dvz/dt = (K_vz vz_d - vz) / tau_vz``; ``dphi/dt = (K_phi phi_d - phi) / tau_phi``;
``dtheta/dt = (K_theta theta_d - theta) / tau_theta``; ``dpsi/dt = wz_d``.

The right-hand side is written once over scalar component operations so that the numpy
path (vectorised over leading axes), the one-state float path (:func:`rk4_scalar`) and the
planner's symbolic casadi path (:mod:`mavtool.plan.casadi_model`) are the same code.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from mavtool.geometry import FloatArray
from mavtool.vehicle.params import BebopParams

NX = 9
NU = 4
STATE_NAMES = ("x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi")
INPUT_NAMES = ("phi_d", "theta_d", "vz_d", "wz_d")
DEFAULT_PARAMS = BebopParams()


def rhs_components(
    x: Sequence[Any], u: Sequence[Any], p: BebopParams, sin: Callable[[Any], Any], cos: Callable[[Any], Any], tan: Callable[[Any], Any]
) -> list[Any]:
    """The 9 components of dx/dt from the 9 state and 4 input components."""
    vx, vy, vz, phi, theta, psi = x[3], x[4], x[5], x[6], x[7], x[8]
    phi_d, theta_d, vz_d, wz_d = u[0], u[1], u[2], u[3]
    c, s = cos(psi), sin(psi)
    a_fwd = p.g * tan(theta) / cos(phi)
    a_left = -p.g * tan(phi)
    v_fwd = c * vx + s * vy
    v_left = -s * vx + c * vy
    acc_fwd = a_fwd - p.a_x * v_fwd
    acc_left = a_left - p.a_y * v_left
    return [
        vx,
        vy,
        vz,
        c * acc_fwd - s * acc_left,
        s * acc_fwd + c * acc_left,
        (p.k_vz * vz_d - vz) / p.tau_vz,
        (p.k_phi * phi_d - phi) / p.tau_phi,
        (p.k_theta * theta_d - theta) / p.tau_theta,
        wz_d,
    ]


def f_continuous(x: FloatArray, u: FloatArray, p: BebopParams = DEFAULT_PARAMS) -> FloatArray:
    """dx/dt for states (..., 9) and inputs (..., 4) (numpy, broadcast over leading axes)."""
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    xs = [x[..., i] for i in range(NX)]
    us = [u[..., i] for i in range(NU)]
    comps = rhs_components(xs, us, p, np.sin, np.cos, np.tan)
    shape = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    return np.stack([np.broadcast_to(c, shape) for c in comps], axis=-1)


def rk4_step(x: FloatArray, u: FloatArray, dt: float, p: BebopParams = DEFAULT_PARAMS) -> FloatArray:
    """One classical Runge-Kutta step of length ``dt`` (s) with ``u`` held constant (numpy)."""
    k1 = f_continuous(x, u, p)
    k2 = f_continuous(x + 0.5 * dt * k1, u, p)
    k3 = f_continuous(x + 0.5 * dt * k2, u, p)
    k4 = f_continuous(x + dt * k3, u, p)
    return np.asarray(x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4))


def rk4_list(f: Callable[[list[float]], list[float]], x: list[float], h: float) -> list[float]:
    """One classical RK4 step of ``h`` seconds of ``dx/dt = f(x)`` on a list of Python floats."""
    k1 = f(x)
    k2 = f([a + 0.5 * h * b for a, b in zip(x, k1, strict=True)])
    k3 = f([a + 0.5 * h * b for a, b in zip(x, k2, strict=True)])
    k4 = f([a + h * b for a, b in zip(x, k3, strict=True)])
    return [a + h / 6.0 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4, strict=True)]


def rk4_scalar(x: list[float], u: list[float], h: float, p: BebopParams = DEFAULT_PARAMS) -> list[float]:
    """One RK4 step of ``h`` seconds of one state on Python floats (the right-hand side of
    :func:`rk4_step`, about 20x faster than numpy for a single state)."""
    def f(y: list[float]) -> list[float]:
        out: list[float] = rhs_components(y, u, p, math.sin, math.cos, math.tan)
        return out

    return rk4_list(f, x, h)


def rollout(x0: FloatArray, u_seq: FloatArray, dt: float, p: BebopParams = DEFAULT_PARAMS, substeps: int = 1) -> FloatArray:
    """States (n+1, 9) from ``x0`` under inputs (n, 4), each held for ``dt`` (RK4, ``substeps`` per dt)."""
    xs = np.empty((len(u_seq) + 1, NX))
    xs[0] = x0
    h = dt / substeps
    for k, u in enumerate(np.asarray(u_seq, dtype=np.float64)):  # a recurrence: sequential by nature
        x = xs[k]
        for _ in range(substeps):
            x = rk4_step(x, u, h, p)
        xs[k + 1] = x
    return xs


def attitude_matrix(phi: FloatArray | float, theta: FloatArray | float, psi: FloatArray | float) -> FloatArray:
    """``R_W_B = Rz(psi) Rx(phi) Ry(theta)`` (..., 3, 3) for the model's Euler angles (rad)."""
    phi, theta, psi = (np.asarray(a, dtype=np.float64) for a in (phi, theta, psi))
    shape = np.broadcast_shapes(phi.shape, theta.shape, psi.shape)
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    one, zero = np.ones(shape), np.zeros(shape)
    Rz = np.stack([np.stack([cp * one, -sp * one, zero], -1), np.stack([sp * one, cp * one, zero], -1), np.stack([zero, zero, one], -1)], -2)
    Rx = np.stack([np.stack([one, zero, zero], -1), np.stack([zero, cf * one, -sf * one], -1), np.stack([zero, sf * one, cf * one], -1)], -2)
    Ry = np.stack([np.stack([ct * one, zero, st * one], -1), np.stack([zero, one, zero], -1), np.stack([-st * one, zero, ct * one], -1)], -2)
    return np.asarray(Rz @ Rx @ Ry)


def euler_from_matrix(R: FloatArray) -> FloatArray:
    """(n, 3) (phi, theta, psi) of ``R = Rz(psi) Rx(phi) Ry(theta)`` (n, 3, 3); psi unwrapped."""
    phi = np.arcsin(np.clip(R[:, 2, 1], -1.0, 1.0))
    theta = np.arctan2(-R[:, 2, 0], R[:, 2, 2])
    psi = np.unwrap(np.arctan2(-R[:, 0, 1], R[:, 1, 1]))
    return np.stack([phi, theta, psi], axis=1)
