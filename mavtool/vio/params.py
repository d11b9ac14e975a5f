"""IMU noise and initialisation parameters of the MSCKF (docs/methods.md §9.2).

Units: rad, m, s. Noise densities are continuous-time (Kalibr's ``imu.yaml`` convention).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

from mavtool.params import Params


@dataclass(frozen=True)
class ImuParams(Params):
    """IMU noise model of the filter and the static-initialisation settings.

    Defaults: the D435i's Bosch BMI055 densities identified in thesis Table A-1
    (docs/methods.md §1.2; the same values as :class:`mavtool.sim.imu_model.ImuNoise`).

    Attributes:
        gyro_white: gyroscope white-noise density N_g, rad/s/sqrt(Hz).
        gyro_walk: gyroscope bias random-walk density K_g, rad/s^2/sqrt(Hz).
        accel_white: accelerometer white-noise density N_a, m/s^2/sqrt(Hz).
        accel_walk: accelerometer bias random-walk density K_a, m/s^3/sqrt(Hz).
        gravity: magnitude of g_W = (0, 0, -gravity), m/s^2.
        still_window: length of the still window static initialisation looks for, s.
        still_block: the still test averages the samples over blocks of this length, s
            (filters out the vibration of idling propellers, tens of Hz).
        still_gyro_std: largest per-axis std of the gyro block means in a still window, rad/s
            (EuRoC V1_01 at rest with propellers idling: <= 0.013; at take-off 0.07).
        still_accel_std: largest per-axis std of the accelerometer block means in a still
            window, m/s^2 (EuRoC V1_01 at rest: <= 0.14; at take-off 0.5-1).
        init_accel_bias_std: prior std of the accelerometer bias per axis, m/s^2 (a still IMU
            cannot tell it from tilt; BMI055 data sheet zero-g offset ~0.1 m/s^2).
        init_gyro_bias_floor: smallest std given to the initial gyro bias per axis, rad/s.
        init_velocity_std: std of the initial velocity (v = 0 at rest), m/s.
        init_position_std: std of the initial position (the origin, a gauge choice), m.
        init_yaw_std: std of the initial yaw about gravity (yaw 0, a gauge choice), rad.
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "gyro_white": "> 0", "gyro_walk": "> 0", "accel_white": "> 0", "accel_walk": "> 0",
        "gravity": "> 0", "still_window": "> 0", "still_block": "> 0", "still_gyro_std": "> 0", "still_accel_std": "> 0",
        "init_accel_bias_std": ">= 0", "init_gyro_bias_floor": ">= 0", "init_velocity_std": ">= 0",
        "init_position_std": ">= 0", "init_yaw_std": ">= 0",
    }

    gyro_white: float = 1.143e-4
    gyro_walk: float = 3.013e-6
    accel_white: float = 1.317e-3
    accel_walk: float = 3.163e-4
    gravity: float = 9.81
    still_window: float = 1.0
    still_block: float = 0.05
    still_gyro_std: float = 0.02
    still_accel_std: float = 0.2
    init_accel_bias_std: float = 0.1
    init_gyro_bias_floor: float = 1e-4
    init_velocity_std: float = 0.01
    init_position_std: float = 1e-3
    init_yaw_std: float = 1e-3
