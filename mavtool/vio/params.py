"""IMU noise and initialisation parameters of the MSCKF (docs/methods.md §9.2).

Units: rad, m, s. Noise densities are continuous-time (Kalibr's ``imu.yaml`` convention).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import ClassVar

from mavtool.camera import D435I_IMU_NOISE
from mavtool.params import Params
from mavtool.vio.frontend_params import FrontEndParams
from mavtool.vio.triangulate import TriangulationParams


@dataclass(frozen=True)
class ImuParams(Params):
    """IMU noise model of the filter and the static-initialisation settings.

    Defaults: the D435i's Bosch BMI055 densities identified in thesis Table A-1
    (docs/methods.md §1.2, :data:`mavtool.camera.D435I_IMU_NOISE`, as the generator's).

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
        still_image_px: a still window also needs the left images at its start and end to agree:
            median corner motion below this, pixels (an IMU cannot tell rest from flight at
            constant velocity).
        init_accel_bias_std: prior std of the accelerometer bias per axis, m/s^2 (a still IMU
            cannot tell it from tilt; BMI055 data sheet zero-g offset ~0.1 m/s^2).
        init_gyro_bias_floor: smallest std given to the initial gyro bias per axis, rad/s.
        init_velocity_std: std of the initial velocity (v = 0 at rest), m/s.
        init_position_std: std of the initial position (the origin, a gauge choice), m.
        init_yaw_std: std of the initial yaw about gravity (yaw 0, a gauge choice), rad.
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "gyro_white": "> 0", "gyro_walk": "> 0", "accel_white": "> 0", "accel_walk": "> 0",
        "gravity": "> 0", "still_window": "> 0", "still_block": "> 0", "still_gyro_std": "> 0", "still_accel_std": "> 0", "still_image_px": "> 0",
        "init_accel_bias_std": ">= 0", "init_gyro_bias_floor": ">= 0", "init_velocity_std": ">= 0",
        "init_position_std": ">= 0", "init_yaw_std": ">= 0",
    }

    gyro_white: float = D435I_IMU_NOISE["gyro_white"]
    gyro_walk: float = D435I_IMU_NOISE["gyro_walk"]
    accel_white: float = D435I_IMU_NOISE["accel_white"]
    accel_walk: float = D435I_IMU_NOISE["accel_walk"]
    gravity: float = 9.81
    still_window: float = 1.0
    still_block: float = 0.05
    still_gyro_std: float = 0.02
    still_accel_std: float = 0.2
    still_image_px: float = 1.0
    init_accel_bias_std: float = 0.1
    init_gyro_bias_floor: float = 1e-4
    init_velocity_std: float = 0.01
    init_position_std: float = 1e-3
    init_yaw_std: float = 1e-3


@dataclass(frozen=True)
class FilterParams(Params):
    """The MSCKF's window, measurement model and safety limits (docs/methods.md §9.4).

    Attributes:
        max_clones: camera clones in the sliding window; when a new clone would exceed it the
            oldest is marginalised after its features have been used (15 Hz: 0.8 s).
        min_track: a feature is used in an update once it has been seen by this many clones.
        max_update_features: at most this many features per update (the longest tracks first).
        feature_sigma_px: std of a feature's image position, pixels (converted to normalised
            coordinates with each camera's focal length).
        fej: first-estimate Jacobians (Li & Mourikis 2013) for propagation and measurements.
        zupt: zero-velocity updates while the MAV stands still.
        zupt_max_disparity_px: still when the median feature motion since the last frame is
            below this (pixels) ...
        zupt_max_gyro: ... and the mean gyro rate (bias-corrected) below this (rad/s).
        zupt_sigma: std of the zero-velocity measurement, m/s.
        max_speed: a speed above this (m/s) is divergence: the filter resets.
        max_position_std: a position std above this (m) is divergence: the filter resets.
        init_gyro_bias_std: prior std of the gyro bias when the filter does not start at rest
            (initialised from a given state), rad/s.
        reset_velocity_std: velocity std after a reset, m/s.
        reset_attitude_std: roll/pitch std after a reset, rad.
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "max_clones": "[3, 60]", "min_track": "[2, 60]", "max_update_features": ">= 1",
        "feature_sigma_px": "> 0", "zupt_max_disparity_px": "> 0", "zupt_max_gyro": "> 0",
        "zupt_sigma": "> 0", "max_speed": "> 0", "max_position_std": "> 0",
        "init_gyro_bias_std": "> 0", "reset_velocity_std": "> 0", "reset_attitude_std": "> 0",
    }

    max_clones: int = 12
    min_track: int = 3
    max_update_features: int = 80
    feature_sigma_px: float = 0.7
    fej: bool = True
    zupt: bool = True
    zupt_max_disparity_px: float = 0.3
    zupt_max_gyro: float = 0.02
    zupt_sigma: float = 0.005
    max_speed: float = 20.0
    max_position_std: float = 5.0
    init_gyro_bias_std: float = 0.005
    reset_velocity_std: float = 0.5
    reset_attitude_std: float = 0.05

    def check(self) -> None:
        self.require(self.min_track <= self.max_clones, "min_track", f"<= max_clones ({self.max_clones})")


@dataclass(frozen=True)
class VioParams(Params):
    """All VIO parameters: ``imu``, ``frontend``, ``filter`` and ``triangulation`` sections
    (``mavtool vio --config vio.yaml``; missing keys keep these defaults)."""

    imu: ImuParams = field(default_factory=ImuParams)
    frontend: FrontEndParams = field(default_factory=FrontEndParams)
    filter: FilterParams = field(default_factory=FilterParams)
    triangulation: TriangulationParams = field(default_factory=TriangulationParams)
