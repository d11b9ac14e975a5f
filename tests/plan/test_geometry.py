"""Planner geometry: exact point-to-ellipsoid distance, chance-constraint tightening, FOV half-spaces."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import erfinv
from scipy.stats import norm

from mavtool.geometry import yaw_matrix
from mavtool.plan.chance import chance_margin, collision_probability_linear, omega, omega_sqrt, quantile
from mavtool.plan.ellipsoid_distance import point_ellipsoid_distance
from mavtool.plan.fov import (
    Intrinsics,
    camera_pose_W,
    frustum_corners_C,
    frustum_halfspaces_C,
    frustum_halfspaces_W,
)
from mavtool.vehicle.dynamics import attitude_matrix


def _brute_force(points: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Min distance to a dense surface sample, refined by a local resampling around the best sample."""
    u = np.linspace(0, 2 * np.pi, 721)
    v = np.linspace(0, np.pi, 361)
    U, V = np.meshgrid(u, v)
    S = np.stack([axes[0] * np.cos(U) * np.sin(V), axes[1] * np.sin(U) * np.sin(V), axes[2] * np.cos(V)], -1).reshape(-1, 3)
    out = []
    for q in points:  # a test oracle: loops are fine here
        d = np.linalg.norm(S - q, axis=1)
        i = int(np.argmin(d))
        ui, vi = U.reshape(-1)[i], V.reshape(-1)[i]
        uu, vv = np.meshgrid(np.linspace(ui - 0.02, ui + 0.02, 201), np.linspace(vi - 0.02, vi + 0.02, 201))
        L = np.stack([axes[0] * np.cos(uu) * np.sin(vv), axes[1] * np.sin(uu) * np.sin(vv), axes[2] * np.cos(vv)], -1).reshape(-1, 3)
        out.append(min(d[i], np.min(np.linalg.norm(L - q, axis=1))))
    return np.array(out)


def test_point_ellipsoid_distance_matches_brute_force() -> None:
    rng = np.random.default_rng(1)
    axes = np.array([0.4, 0.7, 0.9])
    pts = rng.uniform(-2.0, 2.0, (40, 3))
    d = point_ellipsoid_distance(pts, np.zeros(3), axes)
    bf = _brute_force(pts, axes)
    inside = np.sum((pts / axes) ** 2, axis=1) < 1
    assert np.all((d < 0) == inside)
    assert np.allclose(np.abs(d), bf, atol=2e-5)


def test_distance_inside_on_symmetry_planes_and_rotated() -> None:
    axes = np.array([0.4, 0.4, 0.9])
    # centre of the human ellipsoid: closest surface at the smaller semi-axis
    assert point_ellipsoid_distance(np.zeros((1, 3)), np.zeros(3), axes)[0] == pytest.approx(-0.4, abs=1e-8)
    pts = np.array([[0.0, 0.0, 0.5], [0.1, 0.0, 0.0], [0.0, 0.0, 2.0], [3.0, 0.0, 0.0]])
    d = point_ellipsoid_distance(pts, np.zeros(3), axes)
    bf = _brute_force(pts, axes)
    assert np.allclose(np.abs(d), bf, atol=2e-5)
    assert d[2] == pytest.approx(1.1, abs=1e-9) and d[3] == pytest.approx(2.6, abs=1e-9)
    # a yawed, shifted ellipsoid equals the same query in its own frame
    c, yaw = np.array([1.0, -2.0, 0.5]), 0.8
    q = np.array([[2.0, -1.0, 0.7]])
    local = (yaw_matrix(-yaw) @ (q[0] - c))[None]
    assert point_ellipsoid_distance(q, c, [0.3, 0.6, 0.9], yaw)[0] == pytest.approx(
        point_ellipsoid_distance(local, np.zeros(3), [0.3, 0.6, 0.9])[0], abs=1e-12
    )


def test_chance_tightening_sphere_closed_form() -> None:
    """Sphere radius a, isotropic Sigma_sum = s^2 I: the constraint holds iff ||p - p_o|| >= a + r + Phi^-1(1 - delta) s."""
    a, r, s, delta = 0.5, 0.4, 0.2, 0.03
    assert quantile(delta) == pytest.approx(math.sqrt(2) * erfinv(1 - 2 * delta), rel=1e-12)
    assert quantile(delta) == pytest.approx(norm.ppf(1 - delta), rel=1e-12)
    Oh = omega_sqrt(np.full(3, a), r)
    S = np.eye(3) * s**2
    d_crit = a + r + norm.ppf(1 - delta) * s
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(20, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    p_o = np.array([1.0, 2.0, 3.0])
    for scale, sign in ((1 - 1e-9, -1), (1 + 1e-9, 1)):
        m = chance_margin(p_o + scale * d_crit * dirs, p_o, Oh, S, delta)
        assert np.all(np.sign(m) == sign)
    # margin in normalised units equals (d - d_crit) / (a + r)
    d = 1.7
    assert chance_margin(p_o + d * dirs[:1], p_o, Oh, S, delta)[0] == pytest.approx((d - d_crit) / (a + r), rel=1e-12)
    # on the boundary the linearised collision probability is delta
    assert collision_probability_linear(p_o + d_crit * dirs[:1], p_o, Oh, S)[0] == pytest.approx(delta, rel=1e-9)


def test_omega_has_the_squares_and_rotation() -> None:
    R = yaw_matrix(0.3)
    Om = omega(np.array([0.4, 0.5, 0.9]), 0.4, R)
    Oh = omega_sqrt(np.array([0.4, 0.5, 0.9]), 0.4, R)
    assert np.allclose(Oh @ Oh, Om)
    # a point on the inflated x_o semi-axis is on the collision boundary
    p = R @ np.array([0.8, 0.0, 0.0])
    assert p @ Om @ p == pytest.approx(1.0)


def test_fov_halfspaces_contain_frustum_corners() -> None:
    cam = Intrinsics()
    h, v = cam.fov_deg()
    assert 85.0 < h < 92.0 and 56.0 < v < 62.0  # D435i infrared ~87 x 58 deg
    A, b = frustum_halfspaces_C(cam, 5.0)
    corners = frustum_corners_C(cam, 5.0)
    slack = corners @ A.T - b
    assert np.all(slack <= 1e-9)
    # each corner lies on two side planes and the far plane
    assert np.all(np.sum(np.abs(slack) < 1e-9, axis=1) == 3)
    assert np.all(np.zeros(3) @ A.T - b <= 1e-12)
    # points just outside each corner (further out in the image, or beyond 5 m) violate
    assert np.all(np.max((corners * [1.01, 1.01, 1.0]) @ A.T - b, axis=1) > 0)
    assert np.all(np.max((corners * 1.01) @ A.T - b, axis=1) > 0)
    centre_ray = corners.mean(axis=0)
    inner = 0.9 * (0.9 * corners + 0.1 * centre_ray)  # shrunk towards the optical axis and nearer
    assert np.all(inner @ A.T - b < 0)


def test_fov_halfspaces_in_world_follow_the_mav() -> None:
    cam = Intrinsics()
    R_W_B = attitude_matrix(0.05, -0.1, 1.2)
    p_W_B = np.array([2.0, -1.0, 1.3])
    T_W_C = camera_pose_W(p_W_B, R_W_B)
    A_W, b_W = frustum_halfspaces_W(cam, T_W_C, 5.0, margin=0.3)
    corners_W = (T_W_C[:3, :3] @ frustum_corners_C(cam, 5.0).T).T + T_W_C[:3, 3]
    assert np.all(corners_W @ A_W.T - b_W <= 1e-9)
    # the MAV itself is strictly inside (margin), a point behind it is outside
    assert np.all(p_W_B @ A_W.T - b_W < 0)
    behind = p_W_B - 1.0 * R_W_B[:, 0]
    assert np.max(behind @ A_W.T - b_W) > 0
    ahead = p_W_B + 3.0 * R_W_B[:, 0]
    assert np.all(ahead @ A_W.T - b_W < 0)


def test_euler_zxy_inverts_attitude_matrix() -> None:
    from mavtool.plan.replay import euler_zxy

    rng = np.random.default_rng(5)
    ang = rng.uniform([-0.5, -0.5, -3.0], [0.5, 0.5, 3.0], (50, 3))
    R = attitude_matrix(ang[:, 0], ang[:, 1], ang[:, 2])
    assert np.allclose(euler_zxy(R), ang, atol=1e-12)
