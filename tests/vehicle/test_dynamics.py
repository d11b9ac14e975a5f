"""Bebop 2 model (docs/methods.md §2, Table A-3): equilibrium, closed-form responses of RK4 and rollout, sign conventions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavtool.vehicle.dynamics import (
    attitude_matrix,
    euler_from_matrix,
    f_continuous,
    rk4_scalar,
    rk4_step,
    rollout,
)
from mavtool.vehicle.params import BebopParams

P = BebopParams()


def test_table_a3_values() -> None:
    assert (P.k_vz, P.k_phi, P.k_theta) == (1.2270, 1.0181, 1.0167)
    assert (P.tau_vz, P.tau_phi, P.tau_theta) == (0.3367, 0.2386, 0.2386)
    assert (P.a_x, P.a_y) == (0.1840, 0.2007)
    # the table's own names, in its order (docs/methods.md §2)
    assert P.table_a3() == {"K_vz": 1.2270, "K_phi": 1.0181, "K_theta": 1.0167, "tau_vz": 0.3367,
                            "tau_phi": 0.2386, "tau_theta": 0.2386, "A_x": 0.1840, "A_y": 0.2007}
    assert list(P.table_a3()) == ["K_vz", "K_phi", "K_theta", "tau_vz", "tau_phi", "tau_theta", "A_x", "A_y"]
    changed = BebopParams.from_table_a3({"K_vz": 2.0, "K_phi": 1.1, "K_theta": 1.2, "tau_vz": 0.5, "tau_phi": 0.3,
                                         "tau_theta": 0.4, "A_x": 0.25, "A_y": 0.35}, g=9.8)
    assert (changed.k_vz, changed.k_phi, changed.k_theta, changed.tau_vz, changed.tau_phi, changed.tau_theta,
            changed.a_x, changed.a_y, changed.g) == (2.0, 1.1, 1.2, 0.5, 0.3, 0.4, 0.25, 0.35, 9.8)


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


def test_vertical_speed_from_a_moving_start_follows_the_closed_form() -> None:
    """tau vz' = K u - vz from vz(0) = v0: vz(t) = K u + (v0 - K u) exp(-t / tau); z is its integral."""
    u = np.tile([0.0, 0.0, -0.4, 0.0], (80, 1))
    x0 = np.zeros(9)
    x0[2], x0[5] = 1.0, 0.5
    dt = 0.02
    xs = rollout(x0, u, dt, substeps=3)
    t = dt * np.arange(81)
    ku, tau = P.k_vz * -0.4, P.tau_vz
    np.testing.assert_allclose(xs[:, 5], ku + (0.5 - ku) * np.exp(-t / tau), atol=1e-9)
    np.testing.assert_allclose(xs[:, 2], 1.0 + ku * t + (0.5 - ku) * tau * (1 - np.exp(-t / tau)), atol=1e-9)
    np.testing.assert_allclose(xs[:, [0, 1, 3, 4, 6, 7, 8]], 0.0, atol=1e-15)


def test_held_tilt_gives_the_first_order_drag_response() -> None:
    """Roll held at phi0 (command phi0 / K_phi) with psi = 0: v_y' = -g tan(phi0) - A_y v_y, so
    v_y(t) = -g tan(phi0) / A_y (1 - exp(-A_y t)) and y(t) its integral; x, v_x stay 0."""
    phi0 = 0.08
    x0 = np.zeros(9)
    x0[6] = phi0
    dt = 0.05
    xs = rollout(x0, np.tile([phi0 / P.k_phi, 0.0, 0.0, 0.0], (200, 1)), dt)
    t = dt * np.arange(201)
    v_inf = -P.g * math.tan(phi0) / P.a_y
    np.testing.assert_allclose(xs[:, 6], phi0, atol=1e-15)
    np.testing.assert_allclose(xs[:, 4], v_inf * (1 - np.exp(-P.a_y * t)), atol=1e-9)
    np.testing.assert_allclose(xs[:, 1], v_inf * (t - (1 - np.exp(-P.a_y * t)) / P.a_y), atol=1e-8)
    np.testing.assert_allclose(xs[:, [0, 3]], 0.0, atol=1e-15)


def test_one_rk4_step_has_the_fourth_order_taylor_growth() -> None:
    """For the linear roll loop x' = (K u - x) / tau one RK4 step of h multiplies the distance to
    K u by 1 - z + z^2/2 - z^3/6 + z^4/24, z = h / tau (the Taylor polynomial of exp(-z))."""
    h = 0.1
    z = h / P.tau_phi
    x = np.zeros(9)
    x[6] = 0.2
    u = np.array([0.05, 0.0, 0.0, 0.0])
    target = P.k_phi * 0.05
    growth = 1 - z + z**2 / 2 - z**3 / 6 + z**4 / 24
    assert rk4_step(x, u, h)[6] == pytest.approx(target + (0.2 - target) * growth, abs=1e-15)


def test_scalar_step_is_the_vectorised_step() -> None:
    rng = np.random.default_rng(11)
    x = rng.normal(size=9) * 0.3
    u = rng.normal(size=4) * 0.2
    model = BebopParams(k_vz=1.1, tau_phi=0.3, a_x=0.25)
    np.testing.assert_allclose(rk4_scalar(x.tolist(), u.tolist(), 0.01, model), rk4_step(x, u, 0.01, model), atol=1e-15)


def test_euler_angles_invert_the_attitude_matrix() -> None:
    """Angles back from R = Rz(psi) Rx(phi) Ry(theta), yaw unwrapped across +-pi."""
    rng = np.random.default_rng(0)
    e = np.stack([rng.uniform(-0.4, 0.4, 50), rng.uniform(-0.4, 0.4, 50), np.linspace(-3, 3.6, 50)], axis=1)
    R = attitude_matrix(e[:, 0], e[:, 1], e[:, 2])
    np.testing.assert_allclose(euler_from_matrix(R), e, atol=1e-12)
    # the factors written out for one set of angles
    phi, theta, psi = 0.2, -0.3, 2.0
    Rz = np.array([[math.cos(psi), -math.sin(psi), 0], [math.sin(psi), math.cos(psi), 0], [0, 0, 1]])
    Rx = np.array([[1, 0, 0], [0, math.cos(phi), -math.sin(phi)], [0, math.sin(phi), math.cos(phi)]])
    Ry = np.array([[math.cos(theta), 0, math.sin(theta)], [0, 1, 0], [-math.sin(theta), 0, math.cos(theta)]])
    np.testing.assert_allclose(attitude_matrix(phi, theta, psi), Rz @ Rx @ Ry, atol=1e-15)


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
