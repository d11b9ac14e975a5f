"""The linearised collision chance constraint (docs/methods.md §6, Eq. 14) by Monte Carlo, and the MAV
covariance propagation of Eq. 17 against closed forms.

Chance constraint, from the method: with ``z = Omega^(1/2) (p - p_o)`` the collision region
``(p - p_o)^T Omega (p - p_o) <= 1`` is the unit ball in z, the relative position is
``N(z0, M)``, ``M = Omega^(1/2) (Sigma + Sigma_o) Omega^(1/2)``, and the constraint is the
tangent half-space of the ball at ``n = z0 / ||z0||`` tightened by ``Phi^-1(1 - delta)`` stds of
``n^T z``. At a MAV position on the constraint's boundary the relative position crosses that
half-space with probability exactly delta; the ball lies inside it, so a collision has
probability <= delta. The test places the MAV on the boundary of the shipped constraint
(bisection along rays on ``chance_margin``) for a rotated ellipsoid and a rotated anisotropic
covariance, samples obstacle positions and counts (a) crossings of the half-space (two-sided:
= delta) and (b) collisions of the MAV sphere with the true ellipsoid, by an exact
point-to-ellipsoid distance written here (one-sided: <= delta). Both within 4 binomial stds.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import sqrtm

from mavtool.plan.chance import chance_margin, omega_sqrt
from mavtool.plan.params import MpcParams
from mavtool.plan.planner import GAMMA0_ATT, GAMMA0_VEL, W_PROCESS_ATT, CcMpcPlanner
from mavtool.vehicle.dynamics import rk4_step
from mavtool.vehicle.params import BebopParams

DELTA = 0.03
R_MAV = 0.4
SAMPLES = 200_000
#: 4 binomial stds of an empirical probability delta from SAMPLES draws
TOL = 4.0 * math.sqrt(DELTA * (1 - DELTA) / SAMPLES)


def _rot(yaw: float, pitch: float) -> np.ndarray:
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return Rz @ Ry


def _distance_outside(q: np.ndarray, axes: np.ndarray, iterations: int = 12) -> np.ndarray:
    """Distance of points q (n, 3) outside the ellipsoid ``sum (x_i / a_i)^2 = 1`` to its surface.

    The closest point is ``x_i = a_i^2 q_i / (a_i^2 + t)`` with t > 0 the root of
    ``g(t) = sum a_i^2 q_i^2 / (a_i^2 + t)^2 - 1`` (Lagrange). g is convex and decreasing with
    g(0) > 0 outside, so Newton's steps from t = 0 rise monotonically to the root (12 steps
    reach it to rounding for the points of these tests).
    """
    a2 = axes**2
    w = a2 * q**2
    t = np.zeros(len(q))
    for _ in range(iterations):
        d = a2 + t[:, None]
        g = np.sum(w / d**2, axis=1) - 1.0
        t = t + g / (2.0 * np.sum(w / d**3, axis=1))
    x = a2 * q / (a2 + t[:, None])
    return np.asarray(np.linalg.norm(q - x, axis=1))


def _sphere_hits_ellipsoid(q: np.ndarray, axes: np.ndarray, r: float) -> np.ndarray:
    """Whether the sphere of radius r at q (n, 3, obstacle frame) touches the ellipsoid with semi-axes ``axes``."""
    rho = np.sqrt(np.sum((q / axes) ** 2, axis=1))
    inside = rho <= 1.0
    hit = inside.copy()
    # q lies on the surface of rho E, which is at least (rho - 1) min(a) from E everywhere
    near = ~inside & ((rho - 1.0) * axes.min() < r)
    hit[near] = _distance_outside(q[near], axes) < r
    return hit


def _boundary_points(p_o: np.ndarray, dirs: np.ndarray, Oh: np.ndarray, S: np.ndarray) -> np.ndarray:
    """MAV positions p_o + s d on the boundary chance_margin = 0 along each ray d (bisection on s)."""
    lo, hi = np.zeros(len(dirs)), np.full(len(dirs), 20.0)
    for _ in range(80):
        s = 0.5 * (lo + hi)
        m = chance_margin(p_o + s[:, None] * dirs, p_o, Oh, S, DELTA)
        lo, hi = np.where(m < 0, s, lo), np.where(m < 0, hi, s)
    return p_o + hi[:, None] * dirs


def test_collision_probability_on_the_constraint_boundary_is_at_most_delta() -> None:
    axes = np.array([1.2, 0.3, 0.6])  # an elongated obstacle: Omega far from isotropic
    R_o = _rot(0.5, 0.3)
    Oh = omega_sqrt(axes, R_MAV, R_o)
    # Omega^(1/2) is the symmetric root of Omega = R diag(1/(a+r)^2) R^T (docs/methods.md §6)
    Omega = R_o @ np.diag(1.0 / (axes + R_MAV) ** 2) @ R_o.T
    np.testing.assert_allclose(Oh, np.real(sqrtm(Omega)), atol=1e-12)
    R_s = _rot(-0.9, 0.7)
    S = R_s @ np.diag(np.array([0.35, 0.05, 0.1]) ** 2) @ R_s.T  # Sigma + Sigma_o: anisotropic, rotated
    p_o = np.array([1.0, 2.0, 1.5])
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(24, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    P = _boundary_points(p_o, dirs, Oh, S)
    obs = p_o + rng.standard_normal((SAMPLES, 3)) @ np.linalg.cholesky(S).T  # obstacle centres ~ N(p_o, S)
    crossed, collided = [], []
    for p in P:  # the 24 MAV positions
        rel = p - obs
        z0 = Oh @ (p - p_o)
        crossed.append(np.mean(rel @ (Oh @ (z0 / np.linalg.norm(z0))) <= 1.0))  # n^T Omega^(1/2) (p - p_o) <= 1
        collided.append(np.mean(_sphere_hits_ellipsoid(rel @ R_o, axes, R_MAV)))
    crossed_a, collided_a = np.array(crossed), np.array(collided)
    assert np.all(np.abs(crossed_a - DELTA) <= TOL), crossed_a
    assert np.all(collided_a <= DELTA + TOL), collided_a
    assert collided_a.max() > DELTA / 2  # the boundary is tight somewhere, not only conservative


def test_positions_inside_the_constraint_collide_less() -> None:
    """Farther out than the boundary (margin > 0) the crossing probability is below delta."""
    axes = np.array([0.4, 0.4, 0.9])
    Oh = omega_sqrt(axes, R_MAV, _rot(1.0, 0.0))
    S = np.diag([0.3, 0.1, 0.05]) ** 2
    p_o = np.zeros(3)
    d = np.array([[0.6, 0.8, 0.0]])
    p = _boundary_points(p_o, d, Oh, S)[0] + 0.2 * d[0]
    assert chance_margin(p, p_o, Oh, S, DELTA) > 0
    obs = np.random.default_rng(1).multivariate_normal(p_o, S, SAMPLES)
    z0 = Oh @ p
    z = (p - obs) @ Oh.T
    assert np.mean(z @ (z0 / np.linalg.norm(z0)) <= 1.0) < DELTA - TOL


def _rk4_polynomial(A: np.ndarray, h: float) -> np.ndarray:
    """One RK4 step of x' = A x is x+ = (I + hA + (hA)^2/2 + (hA)^3/6 + (hA)^4/24) x."""
    hA = h * A
    return np.asarray(np.eye(len(A)) + hA + hA @ hA / 2 + hA @ hA @ hA / 6 + hA @ hA @ hA @ hA / 24)


def test_covariance_propagation_at_hover_is_the_lti_closed_form() -> None:
    """At hover (psi = 0, u = 0) the model's Jacobian is constant: p' = v, vx' = g theta - A_x vx,
    vy' = -g phi - A_y vy, vz' = -vz / tau_vz, phi' = -phi / tau_phi, theta' = -theta / tau_theta,
    psi' = 0. Then Gamma_k = F^k Gamma_0 F^kT + sum_{j<k} F^j W F^jT (Eq. 17 unrolled)."""
    m = BebopParams()
    prm = MpcParams(n_steps=12)
    A = np.zeros((9, 9))
    A[0:3, 3:6] = np.eye(3)
    A[3, 3], A[3, 7] = -m.a_x, m.g
    A[4, 4], A[4, 6] = -m.a_y, -m.g
    A[5, 5], A[6, 6], A[7, 7] = -1 / m.tau_vz, -1 / m.tau_phi, -1 / m.tau_theta
    F = _rk4_polynomial(A, prm.dt)
    rng = np.random.default_rng(2)
    B = rng.normal(size=(9, 9)) * 0.1
    G0 = B @ B.T + np.eye(9) * 1e-3  # a full initial covariance (correlations everywhere)
    W = np.diag([prm.w_process_pos] * 3 + [prm.w_process_vel] * 3 + [W_PROCESS_ATT] * 3)
    planner = CcMpcPlanner(prm, m, sigma0=G0)
    x = np.zeros(9)
    x[2] = 1.0
    xs, us = np.tile(x, (prm.n_steps + 1, 1)), np.zeros((prm.n_steps, 4))
    sigma = planner.propagate_covariance(xs, us)
    for k in range(1, prm.n_steps + 1):
        Fk = np.linalg.matrix_power(F, k)
        Gk = Fk @ G0 @ Fk.T + sum(np.linalg.matrix_power(F, j) @ W @ np.linalg.matrix_power(F, j).T for j in range(k))
        np.testing.assert_allclose(sigma[k - 1], Gk[:3, :3], rtol=1e-9, atol=1e-15)
    # with the default Gamma_0 = diag(sigma0_pos^2 I, GAMMA0_VEL I, GAMMA0_ATT I)
    G0d = np.diag([prm.sigma0_pos**2] * 3 + [GAMMA0_VEL] * 3 + [GAMMA0_ATT] * 3)
    sigma_d = CcMpcPlanner(prm, m).propagate_covariance(xs, us)
    np.testing.assert_allclose(sigma_d[0], (F @ G0d @ F.T + W)[:3, :3], rtol=1e-9)


def test_covariance_propagation_along_a_manoeuvre_uses_each_stages_jacobian() -> None:
    """Along a moving, turning plan F_k is the Jacobian of the RK4 step at (x_k, u_k): compared with
    central differences of the numpy RK4 and the recurrence written here."""
    m = BebopParams()
    prm = MpcParams(n_steps=8)
    rng = np.random.default_rng(4)
    us = rng.uniform(-0.15, 0.15, (prm.n_steps, 4))
    xs = np.empty((prm.n_steps + 1, 9))
    xs[0] = [0.0, 0.0, 1.0, 1.2, -0.4, 0.1, 0.05, -0.08, 0.7]
    for k in range(prm.n_steps):
        xs[k + 1] = rk4_step(xs[k], us[k], prm.dt, m)
    G = np.diag([0.02, 0.03, 0.01, 0.04, 0.02, 0.01, 1e-3, 2e-3, 5e-3])
    W = np.diag([prm.w_process_pos] * 3 + [prm.w_process_vel] * 3 + [W_PROCESS_ATT] * 3)
    sigma = CcMpcPlanner(prm, m, sigma0=G).propagate_covariance(xs, us)
    eps = 1e-6
    for k in range(prm.n_steps):
        Fk = np.stack([(rk4_step(xs[k] + eps * e, us[k], prm.dt, m) - rk4_step(xs[k] - eps * e, us[k], prm.dt, m)) / (2 * eps)
                       for e in np.eye(9)], axis=1)
        G = Fk @ G @ Fk.T + W
        np.testing.assert_allclose(sigma[k], G[:3, :3], rtol=1e-6, atol=1e-12)
