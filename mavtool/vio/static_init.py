"""Static initialisation: a still window in the IMU data gives tilt, gyro bias and P0.

Still window: the first ``still_window`` seconds whose per-axis standard deviations of the
``still_block``-second block means stay below ``still_gyro_std`` (rad/s) and
``still_accel_std`` (m/s^2). Block means, not raw samples: idling propellers vibrate the IMU
at tens of Hz (EuRoC V1_01 at rest: raw accelerometer std up to 1 m/s^2, block-mean std of
0.05 s blocks <= 0.14 m/s^2; at take-off 0.5-1 m/s^2).
In it, with u = mean(a_m) / |mean(a_m)| (at rest the accelerometer reads -R_W_I^T g_W):
R_W_I has yaw 0 and R_W_I^T e_z = u, b_g = mean(w_m), b_a = 0, v = 0, p = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavtool.errors import BadInput
from mavtool.geometry import FloatArray, skew
from mavtool.vio.params import ImuParams
from mavtool.vio.propagate import ImuSamples
from mavtool.vio.state import BA, BG, IMU_DIM, THETA, ImuState
from mavtool.vio.state import P as POS
from mavtool.vio.state import V as VEL


def _sliding_std(x: FloatArray, n: int) -> FloatArray:
    """Per-axis std (population) of every run of n consecutive rows: (len - n + 1, 3)."""
    c1 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x - x[0], axis=0)])
    c2 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum((x - x[0]) ** 2, axis=0)])
    m = (c1[n:] - c1[:-n]) / n
    var = (c2[n:] - c2[:-n]) / n - m * m
    return np.sqrt(np.maximum(var, 0.0))


def still_window(samples: ImuSamples, params: ImuParams) -> tuple[int, int] | None:
    """Sample indices [i0, i1) of the first still window, or None when there is none.

    The samples are averaged in blocks of ``still_block`` s (from the first stamp); a window of
    ``still_window / still_block`` consecutive non-empty blocks is still when the per-axis std
    of its block means is at most ``still_gyro_std`` and ``still_accel_std``.
    """
    t = np.asarray(samples.t, dtype=np.float64)
    if t.size < 2:
        return None
    blk = np.floor((t - t[0]) / params.still_block).astype(np.int64)
    nb = int(blk[-1]) + 1
    m = max(2, round(params.still_window / params.still_block))
    if nb < m:
        return None
    count = np.bincount(blk, minlength=nb).astype(np.float64)
    safe = np.maximum(count, 1.0)[:, None]

    def block_means(x: FloatArray) -> FloatArray:
        x = np.asarray(x, dtype=np.float64)
        return np.stack([np.bincount(blk, weights=x[:, j], minlength=nb) for j in range(3)], axis=1) / safe

    sw = _sliding_std(block_means(samples.w), m).max(axis=1)
    sa = _sliding_std(block_means(samples.a), m).max(axis=1)
    empty = np.concatenate([[0], np.cumsum(count == 0)])
    full = (empty[m:] - empty[:-m]) == 0
    ok = np.flatnonzero(full & (sw <= params.still_gyro_std) & (sa <= params.still_accel_std))
    if ok.size == 0:
        return None
    k = int(ok[0])
    return int(np.searchsorted(blk, k)), int(np.searchsorted(blk, k + m))


def tilt_from_accel(f: FloatArray) -> FloatArray:
    """R_W_I (3, 3) with yaw 0 and R_W_I^T e_z along the mean specific force f (3,)."""
    u = np.asarray(f, dtype=np.float64) / np.linalg.norm(f)
    pitch = np.arctan2(-u[0], np.hypot(u[1], u[2]))
    roll = np.arctan2(u[1], u[2])
    cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return Ry @ Rx


@dataclass(frozen=True)
class StaticInit:
    """Initial state at the end of the still window, its covariance P0 (15, 15), the window [i0, i1)."""

    state: ImuState
    P0: FloatArray
    window: tuple[int, int]


def static_init(samples: ImuSamples, params: ImuParams) -> StaticInit:
    """Initial state and covariance from the first still window (BadInput when there is none).

    P0: tilt from the accelerometer's mean noise and the b_a prior (a bias tilts the gravity
    direction: dtheta_tilt = [u]x (b_a + n_mean) / g, correlated with db_a), yaw, v, p from the
    ``init_*`` stds, b_g from the window's sample variance over n (floored).
    """
    win = still_window(samples, params)
    if win is None:
        raise BadInput(None, f"no still IMU window of {params.still_window} s found")
    i0, i1 = win
    w = np.asarray(samples.w, dtype=np.float64)[i0:i1]
    a = np.asarray(samples.a, dtype=np.float64)[i0:i1]
    n = i1 - i0
    f = a.mean(axis=0)
    u = f / np.linalg.norm(f)
    R = tilt_from_accel(f)
    state = ImuState(float(samples.t[i1 - 1]), R, w.mean(axis=0), np.zeros(3), np.zeros(3), np.zeros(3))
    g = params.gravity
    S_ba = np.eye(3) * params.init_accel_bias_std**2
    S_mean = np.diag(a.var(axis=0, ddof=1) / n)
    U = skew(u)
    P0 = np.zeros((IMU_DIM, IMU_DIM))
    P0[THETA, THETA] = U @ (S_ba + S_mean) @ U.T / g**2 + params.init_yaw_std**2 * np.outer(u, u)
    P0[THETA, BA] = U @ S_ba / g
    P0[BA, THETA] = P0[THETA, BA].T
    P0[BA, BA] = S_ba
    P0[BG, BG] = np.diag(np.maximum(w.var(axis=0, ddof=1) / n, params.init_gyro_bias_floor**2))
    P0[VEL, VEL] = np.eye(3) * params.init_velocity_std**2
    P0[POS, POS] = np.eye(3) * params.init_position_std**2
    return StaticInit(state, P0, win)
