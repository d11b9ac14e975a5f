"""A feature-level world for filter tests: exact IMU from a known motion, landmarks on the walls
of a room, stereo observations projected by the true poses (no images, no front end)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavtool.camera import PinholeCamera
from mavtool.sim.motion import BodyState, G, MavMotion, Sinusoids
from mavtool.vio.calibration import StereoCalibration
from mavtool.vio.frontend import StereoFrame
from mavtool.vio.propagate import ImuSamples
from mavtool.vio.state import ImuState
from mavtool.vio.undistort import CameraModel

CAM = PinholeCamera(424, 240, 212.0, 212.0, 212.0, 120.0)
R_I_C = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # optical z along I's x
T_I_C1 = np.eye(4)
T_I_C1[:3, :3] = R_I_C
T_I_C1[:3, 3] = (0.01, 0.02, -0.005)
T_C1_C2 = np.eye(4)
T_C1_C2[0, 3] = 0.05
CALIB = StereoCalibration(CameraModel(CAM), CameraModel(CAM), T_I_C1, T_C1_C2, 0.0, "test")

#: the flight: ~1 m/s through a 8 x 6 x 3 m room with a yaw sweep
FLIGHT = MavMotion(
    x=Sinusoids(0.0, (1.5,), (0.3,), (0.0,)),
    y=Sinusoids(0.0, (1.0,), (0.4,), (0.5,)),
    z=Sinusoids(1.4, (0.2,), (0.5,), (1.0,)),
    yaw=Sinusoids(0.0, (0.6,), (0.2,), (0.0,)),
)
#: standing still, level, facing +x
STILL = MavMotion(Sinusoids(-1.0), Sinusoids(0.0), Sinusoids(1.2), Sinusoids(0.0), tilt_from_accel=False)


def landmarks(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) points on the walls, floor and ceiling of the room [-4, 4] x [-3, 3] x [0, 3] m."""
    lo, hi = np.array([-4.0, -3.0, 0.0]), np.array([4.0, 3.0, 3.0])
    p = lo + rng.random((n, 3)) * (hi - lo)
    face = rng.integers(0, 6, n)
    axis, side = face % 3, face // 3
    p[np.arange(n), axis] = np.where(side == 0, lo[axis], hi[axis])
    return p


@dataclass(frozen=True)
class World:
    truth: BodyState
    imu: ImuSamples
    frames: list[StereoFrame]
    b_g: np.ndarray
    b_a: np.ndarray

    def state_at(self, k: int, with_bias: bool = False) -> ImuState:
        s = self.truth
        b_g = self.b_g if with_bias else np.zeros(3)
        b_a = self.b_a if with_bias else np.zeros(3)
        return ImuState(s.t[k], s.R_W_X[k], b_g, s.v_W[k], b_a, s.p_W[k])

    def index(self, t: float) -> int:
        return int(np.argmin(np.abs(self.truth.t - t)))


def make_world(motion: MavMotion, duration: float, *, seed: int = 0, imu_noise: tuple[float, float] = (0.0, 0.0),
               pixel_sigma: float = 0.0, b_g: tuple[float, float, float] = (0.0, 0.0, 0.0),
               b_a: tuple[float, float, float] = (0.0, 0.0, 0.0), n_points: int = 1500,
               rate_hz: float = 400.0, frame_hz: float = 15.0) -> World:
    """IMU at ``rate_hz`` with white noise densities ``imu_noise`` = (gyro, accel) and constant biases;
    stereo frames at ``frame_hz`` with normalised-coordinate noise ``pixel_sigma / f``."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration + 1e-9, 1.0 / rate_hz)
    s = motion.state(t)
    f_I = np.einsum("nji,nj->ni", s.R_W_X, s.a_W + np.array([0.0, 0.0, G]))
    w = s.omega_X + np.asarray(b_g) + rng.standard_normal((t.size, 3)) * imu_noise[0] * np.sqrt(rate_hz)
    a = f_I + np.asarray(b_a) + rng.standard_normal((t.size, 3)) * imu_noise[1] * np.sqrt(rate_hz)
    imu = ImuSamples(t, w, a)
    pts = landmarks(n_points, rng)
    frames = []
    step = round(rate_hz / frame_hz)
    sig = pixel_sigma / CAM.fx
    for k in range(step, t.size, step):
        R_W_C1 = s.R_W_X[k] @ R_I_C
        p_W_C1 = s.p_W[k] + s.R_W_X[k] @ T_I_C1[:3, 3]
        p1 = (pts - p_W_C1) @ R_W_C1
        p2 = p1 - T_C1_C2[:3, 3]
        vis = (p1[:, 2] > 0.3) & (p2[:, 2] > 0.3)
        xy1 = p1[:, :2] / p1[:, 2:3]
        xy2 = p2[:, :2] / p2[:, 2:3]
        uv1 = xy1 * CAM.fx + (CAM.cx, CAM.cy)
        uv2 = xy2 * CAM.fx + (CAM.cx, CAM.cy)
        for uv in (uv1, uv2):
            vis &= (uv[:, 0] > 5) & (uv[:, 0] < CAM.width - 5) & (uv[:, 1] > 5) & (uv[:, 1] < CAM.height - 5)
        ids = np.flatnonzero(vis).astype(np.int64)
        n = ids.size
        xl = xy1[ids] + sig * rng.standard_normal((n, 2))
        xr = xy2[ids] + sig * rng.standard_normal((n, 2))
        frames.append(StereoFrame(float(t[k]), ids, (xl * CAM.fx + (CAM.cx, CAM.cy)).astype(np.float32),
                                  (xr * CAM.fx + (CAM.cx, CAM.cy)).astype(np.float32), xl, xr))
    return World(s, imu, frames, np.asarray(b_g, float), np.asarray(b_a, float))
