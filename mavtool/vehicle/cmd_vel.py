"""The Bebop 2 driver's velocity command (bebop_autonomy ``cmd_vel``, geometry_msgs/Twist) and the model inputs.

``cmd_vel`` is normalised by the input limits ``u_max`` = (tilt, tilt, vz_max, wz_max)
(:attr:`mavtool.vehicle.params.InputLimits.u_max`):
``linear.x = theta_d / tilt_max`` (forward), ``linear.y = -phi_d / tilt_max`` (left),
``linear.z = vz_d / vz_max``, ``angular.z = wz_d / wz_max``; model inputs
``u = [phi_d, theta_d, vz_d, wz_d]`` (rad, rad, m/s, rad/s).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mavtool.geometry import FloatArray

#: the cmd_vel convention in one line (written into the truth of synthetic logs)
CMD_CONVENTION = ("bebop_autonomy: linear.x = theta_d/tilt_max, linear.y = -phi_d/tilt_max, "
                  "linear.z = vz_d/vz_max, angular.z = wz_d/wz_max")


def inputs_to_cmd_vel(u: FloatArray, u_max: Sequence[float]) -> FloatArray:
    """Model inputs (..., 4) -> bebop_autonomy ``cmd_vel`` (linear.x, linear.y, linear.z, angular.z), normalised."""
    u = np.asarray(u, dtype=np.float64)
    return np.stack([u[..., 1] / u_max[1], -u[..., 0] / u_max[0], u[..., 2] / u_max[2], u[..., 3] / u_max[3]], axis=-1)


def cmd_vel_to_inputs(cmd: FloatArray, u_max: Sequence[float]) -> FloatArray:
    """Normalised ``cmd_vel`` (n, 4) = (linear.x, linear.y, linear.z, angular.z) -> model inputs (n, 4)."""
    return np.stack([-cmd[:, 1] * u_max[0], cmd[:, 0] * u_max[1], cmd[:, 2] * u_max[2], cmd[:, 3] * u_max[3]], axis=1)
