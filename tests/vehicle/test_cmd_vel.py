"""The driver's normalised cmd_vel (bebop_autonomy) and the model inputs; the vehicle's input limits."""

from __future__ import annotations

import math

import numpy as np

from mavtool.vehicle.cmd_vel import cmd_vel_to_inputs, inputs_to_cmd_vel
from mavtool.vehicle.params import BEBOP_LIMITS, InputLimits


def test_cmd_vel_mapping() -> None:
    """linear.x = theta_d / tilt, linear.y = -phi_d / tilt, linear.z = vz_d / vz_max, angular.z = wz_d / wz_max."""
    u = np.array([0.1, -0.2, 0.5, 0.3])
    cmd = inputs_to_cmd_vel(u, (0.2, 0.4, 1.0, 0.6))
    assert np.allclose(cmd, [-0.5, -0.5, 0.5, 0.5])
    np.testing.assert_allclose(cmd_vel_to_inputs(np.array([[-0.5, -0.5, 0.5, 0.5]]), (0.2, 0.4, 1.0, 0.6)), [u], atol=1e-15)


def test_round_trip_with_the_vehicle_limits() -> None:
    u = np.random.default_rng(0).uniform(-0.2, 0.2, (20, 4))
    np.testing.assert_allclose(cmd_vel_to_inputs(inputs_to_cmd_vel(u, BEBOP_LIMITS.u_max), BEBOP_LIMITS.u_max), u, atol=1e-15)


def test_input_limits_in_model_units() -> None:
    """Tilt 12 deg, |vz| 1 m/s, yaw rate 90 deg/s (docs/methods.md §6) as rad, rad, m/s, rad/s."""
    np.testing.assert_allclose(BEBOP_LIMITS.u_max, (12 * math.pi / 180, 12 * math.pi / 180, 1.0, math.pi / 2), rtol=1e-15)
    np.testing.assert_allclose(InputLimits(30.0, 2.0, 45.0).u_max, (math.pi / 6, math.pi / 6, 2.0, math.pi / 4), rtol=1e-15)
