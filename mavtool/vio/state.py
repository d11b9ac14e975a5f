"""Nominal IMU state, its 15-dim error state, camera clones and their covariance slots.

Frames: W world (z up, gravity g_W = (0, 0, -g)), I the IMU. ``R`` is R_W_I (maps I vectors
to W), ``p`` the IMU origin in W (m), ``v`` its velocity in W (m/s), ``b_g`` (rad/s) and
``b_a`` (m/s^2) the gyro and accelerometer biases in I.

Error state (15, this order): ``dx = (dtheta, db_g, dv, db_a, dp)`` at slices
:data:`THETA`, :data:`BG`, :data:`V`, :data:`BA`, :data:`P`, with the right (local)
perturbation of the orientation

    R_true = R @ so3_exp(dtheta),  b_true = b + db,  v_true = v + dv,  p_true = p + dp,

i.e. dtheta is a rotation vector in the IMU frame. A clone (R_W_I, p_W_I at an image stamp)
has the 6-dim error (dtheta, dp) with the same convention; the full covariance is ordered
(IMU 15, clone 0, clone 1, ...), clone i at rows ``15 + 6 i ... 15 + 6 i + 5``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mavtool.geometry import FloatArray
from mavtool.lie import so3_exp, so3_log

IMU_DIM = 15
CLONE_DIM = 6
THETA = slice(0, 3)
BG = slice(3, 6)
V = slice(6, 9)
BA = slice(9, 12)
P = slice(12, 15)


def _vec(x: FloatArray) -> FloatArray:
    return np.asarray(x, dtype=np.float64).reshape(3)


@dataclass(frozen=True)
class ImuState:
    """Nominal IMU state at time ``t`` (s); arrays are copied to float64 on construction."""

    t: float
    R: FloatArray = field(default_factory=lambda: np.eye(3))
    b_g: FloatArray = field(default_factory=lambda: np.zeros(3))
    v: FloatArray = field(default_factory=lambda: np.zeros(3))
    b_a: FloatArray = field(default_factory=lambda: np.zeros(3))
    p: FloatArray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", float(self.t))
        object.__setattr__(self, "R", np.asarray(self.R, dtype=np.float64).reshape(3, 3).copy())
        for name in ("b_g", "v", "b_a", "p"):
            object.__setattr__(self, name, _vec(getattr(self, name)).copy())


@dataclass(frozen=True)
class Clone:
    """Camera-state clone: the IMU pose (R_W_I, p_W_I in m) at image stamp ``t`` (s)."""

    t: float
    R: FloatArray
    p: FloatArray


def boxplus(x: ImuState, dx: FloatArray) -> ImuState:
    """x [+] dx: the state whose error from ``x`` is ``dx`` (15,), right perturbation."""
    dx = np.asarray(dx, dtype=np.float64)
    return ImuState(x.t, x.R @ so3_exp(dx[THETA]), x.b_g + dx[BG], x.v + dx[V], x.b_a + dx[BA], x.p + dx[P])


def boxminus(y: ImuState, x: ImuState) -> FloatArray:
    """y [-] x: the error (15,) with ``boxplus(x, y [-] x) == y`` (rotation angle below pi)."""
    dx = np.empty(IMU_DIM)
    dx[THETA] = so3_log(x.R.T @ y.R)
    dx[BG], dx[V], dx[BA], dx[P] = y.b_g - x.b_g, y.v - x.v, y.b_a - x.b_a, y.p - x.p
    return dx


def clone_of(x: ImuState) -> Clone:
    """The clone of the IMU pose of ``x`` at its time."""
    return Clone(x.t, x.R.copy(), x.p.copy())


def clone_slot(i: int) -> slice:
    """Rows/columns of clone ``i`` (0-based) in the full covariance."""
    return slice(IMU_DIM + CLONE_DIM * i, IMU_DIM + CLONE_DIM * (i + 1))


def clone_jacobian(n: int) -> FloatArray:
    """J (6, n): the new clone's error from the full error state of dimension ``n``.

    The clone copies the IMU pose, so dtheta_C = dtheta and dp_C = dp (same perturbation).
    """
    if n < IMU_DIM or (n - IMU_DIM) % CLONE_DIM:
        raise ValueError(f"covariance dimension {n} is not 15 + 6 k")
    J = np.zeros((CLONE_DIM, n))
    J[0:3, THETA] = np.eye(3)
    J[3:6, P] = np.eye(3)
    return J


def augment(P_full: FloatArray) -> FloatArray:
    """P_aug = [I; J] P [I; J]^T: the covariance with a clone of the current IMU pose appended."""
    P_full = np.asarray(P_full, dtype=np.float64)
    n = P_full.shape[0]
    A = np.vstack([np.eye(n), clone_jacobian(n)])
    out = A @ P_full @ A.T
    return 0.5 * (out + out.T)


def remove_clones(P_full: FloatArray, indices: list[int] | tuple[int, ...] | FloatArray) -> FloatArray:
    """Marginalise clones ``indices`` (0-based): their rows and columns are dropped."""
    P_full = np.asarray(P_full, dtype=np.float64)
    drop = np.zeros(P_full.shape[0], dtype=bool)
    for i in np.asarray(indices, dtype=int).reshape(-1):
        drop[clone_slot(int(i))] = True
    keep = ~drop
    return P_full[np.ix_(keep, keep)]
