"""A VioResult built by hand for the output tests: the IMU flies a horizontal circle, heading along
its velocity, with known covariances (no filter involved)."""

from __future__ import annotations

import numpy as np

from mavtool.geometry import FloatArray
from mavtool.vio.result import Reset, VioResult

#: circle radius (m), angular rate (rad/s), height (m), frame period (s)
RADIUS, RATE, HEIGHT, DT = 2.0, 0.5, 1.0, 1.0 / 15.0
#: orientation variances (rad^2, in I),
#: position variances (m^2, in W), the dtheta_x-dp_y cross-covariance (rad m), velocity variances
P_THETA = np.array([1e-4, 2e-4, 3e-4])
P_POS = np.array([4e-2, 5e-2, 6e-2])
C_THX_PY = 1e-3
P_VEL = np.array([1e-3, 2e-3, 3e-3])


def rot_z(a: FloatArray) -> FloatArray:
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((*np.shape(a), 3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def circle_result(n: int = 30, t0: float = 0.0) -> VioResult:
    """``n`` frames from ``t0`` at 15 Hz: p = r (cos wt, sin wt) at HEIGHT, yaw = wt + 90 deg
    (so R_W_I at t = 0 is a rotation of 90 deg about z), v_I = (r w, 0, 0)."""
    t = t0 + DT * np.arange(n)
    a = RATE * t
    p = np.column_stack([RADIUS * np.cos(a), RADIUS * np.sin(a), np.full(n, HEIGHT)])
    v = np.column_stack([-RADIUS * RATE * np.sin(a), RADIUS * RATE * np.cos(a), np.zeros(n)])
    cov = np.zeros((n, 6, 6))
    cov[:, :3, :3] = np.diag(P_THETA)
    cov[:, 3:, 3:] = np.diag(P_POS)
    cov[:, 0, 4] = cov[:, 4, 0] = C_THX_PY  # dtheta_x (I) with dp_y (W)
    k = np.arange(n)
    return VioResult(
        t=t, R_W_I=rot_z(a + np.pi / 2), p_W_I=p, v_W=v, b_g=np.zeros((n, 3)), b_a=np.zeros((n, 3)),
        cov_pose=cov, cov_vel=np.broadcast_to(np.diag(P_VEL), (n, 3, 3)).copy(),
        front_end_ms=(10.0 + k % 5).astype(np.float64), filter_ms=(2.0 + k % 3).astype(np.float64), tracked=(100 + k).astype(np.int64),
        used=(40 + k % 7).astype(np.int64), gated=(k % 2).astype(np.int64), zupt=np.zeros(n, bool),
        resets=(Reset(frame=n // 2, t=float(t[n // 2]), reason="speed 25 m/s > max_speed 20 m/s"),),
        init={"method": "truth", "t": float(t[0]), "skipped_frames": 0},
    )
