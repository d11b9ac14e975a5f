"""Bebop 2 model (SPEC §2, Table A-3): equilibrium, first-order responses, sign conventions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavtool.plan.model import (
    attitude_matrix,
    casadi_functions,
    f_continuous,
    inputs_to_cmd_vel,
    rk4_step,
    rollout,
)
from mavtool.plan.params import BebopParams

P = BebopParams()


def test_table_a3_values() -> None:
    assert (P.k_vz, P.k_phi, P.k_theta) == (1.2270, 1.0181, 1.0167)
    assert (P.tau_vz, P.tau_phi, P.tau_theta) == (0.3367, 0.2386, 0.2386)
    assert (P.a_x, P.a_y) == (0.1840, 0.2007)


def test_hover_is_an_equilibrium() -> None:
    x = np.array([1.0, -2.0, 1.5, 0, 0, 0, 0, 0, 0.7])
    assert np.allclose(f_continuous(x, np.zeros(4)), 0.0)
    xs = rollout(x, np.zeros((50, 4)), 0.06)
    assert np.allclose(xs, x)


@pytest.mark.parametrize(("index", "gain", "tau"), [(6, P.k_phi, P.tau_phi), (7, P.k_theta, P.tau_theta), (5, P.k_vz, P.tau_vz)])
def test_first_order_step_responses(index: int, gain: float, tau: float) -> None:
    """phi, theta, vz follow K u (1 - exp(-t / tau)) for a step input (closed form)."""
    u_index = {6: 0, 7: 1, 5: 2}[index]
    u = np.zeros((100, 4))
    u[:, u_index] = 0.1
    xs = rollout(np.zeros(9), u, 0.01)
    t = 0.01 * np.arange(101)
    expected = gain * 0.1 * (1.0 - np.exp(-t / tau))
    assert np.max(np.abs(xs[:, index] - expected)) < 1e-8
    # one time constant: 63.2 % of the static gain
    assert xs[round(tau / 0.01), index] == pytest.approx(gain * 0.1 * (1 - math.exp(-round(tau / 0.01) * 0.01 / tau)), rel=1e-6)


def test_yaw_integrates_rate() -> None:
    u = np.zeros((100, 4))
    u[:, 3] = 0.5
    xs = rollout(np.zeros(9), u, 0.01)
    assert xs[-1, 8] == pytest.approx(0.5, abs=1e-12)


def test_signs_pitch_forward_roll_right() -> None:
    """Positive pitch accelerates along the heading; positive roll accelerates to the right (-y_B)."""
    psi = 0.6
    x = np.zeros(9)
    x[8] = psi
    x[7] = 0.1
    a = f_continuous(x, np.zeros(4))[3:5]
    assert np.allclose(a, P.g * math.tan(0.1) * np.array([math.cos(psi), math.sin(psi)]))
    x[7], x[6] = 0.0, 0.1
    a = f_continuous(x, np.zeros(4))[3:5]
    right = np.array([math.sin(psi), -math.cos(psi)])  # -y_B in W
    assert np.allclose(a, P.g * math.tan(0.1) * right)


def test_tilt_acceleration_is_thrust_direction() -> None:
    """The model's horizontal acceleration equals g * (R_W_B e_z)_xy / (R_W_B e_z)_z for R = Rz Rx Ry."""
    rng = np.random.default_rng(3)
    x = np.zeros((200, 9))
    x[:, 6:9] = rng.uniform([-0.3, -0.3, -3], [0.3, 0.3, 3], (200, 3))
    a = f_continuous(x, np.zeros(4))[:, 3:5]
    ez = attitude_matrix(x[:, 6], x[:, 7], x[:, 8])[:, :, 2]
    assert np.allclose(a, P.g * ez[:, :2] / ez[:, 2:3], atol=1e-12)


def test_drag_in_yaw_frame_and_terminal_speed() -> None:
    """Constant pitch: forward speed tends to g tan(theta) / A_x; drag acts in the yaw frame."""
    x = np.zeros(9)
    x[7] = 0.05
    x[8] = 1.0
    xs = rollout(x, np.tile([0.0, 0.05 / P.k_theta, 0.0, 0.0], (300, 1)), 0.1)
    v_end = xs[-1, 3:5]
    v_term = P.g * math.tan(0.05) / P.a_x
    assert np.linalg.norm(v_end) == pytest.approx(v_term * (1 - math.exp(-P.a_x * 30.0)), rel=1e-3)
    assert math.atan2(v_end[1], v_end[0]) == pytest.approx(1.0, abs=1e-9)


def test_casadi_matches_numpy() -> None:
    _, F, J = casadi_functions(P, 0.06)
    rng = np.random.default_rng(0)
    x = rng.normal(size=9) * 0.3
    u = rng.normal(size=4) * 0.2
    assert np.allclose(np.asarray(F(x, u)).ravel(), rk4_step(x, u, 0.06), atol=1e-12)
    eps = 1e-6
    num = np.stack([(rk4_step(x + eps * e, u, 0.06) - rk4_step(x - eps * e, u, 0.06)) / (2 * eps) for e in np.eye(9)], axis=1)
    assert np.allclose(np.asarray(J(x, u)), num, atol=1e-6)


def test_cmd_vel_mapping() -> None:
    u = np.array([0.1, -0.2, 0.5, 0.3])
    cmd = inputs_to_cmd_vel(u, (0.2, 0.4, 1.0, 0.6))
    assert np.allclose(cmd, [-0.5, -0.5, 0.5, 0.5])


def test_euler_zxy_inverts_attitude_matrix() -> None:
    from mavtool.plan.replay import euler_zxy

    rng = np.random.default_rng(5)
    ang = rng.uniform([-0.5, -0.5, -3.0], [0.5, 0.5, 3.0], (50, 3))
    R = attitude_matrix(ang[:, 0], ang[:, 1], ang[:, 2])
    assert np.allclose(euler_zxy(R), ang, atol=1e-12)
