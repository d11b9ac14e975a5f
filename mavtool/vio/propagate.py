"""IMU propagation of the MSCKF: RK4 of the nominal state, the error-state transition and noise.

Conventions: :mod:`mavtool.vio.state` (error order dtheta, db_g, dv, db_a, dp; right
perturbation R_true = R @ so3_exp(dtheta)). Nominal dynamics with bias-corrected inputs
w = w_m - b_g (rad/s, I frame), a = a_m - b_a (m/s^2, specific force in I):

    R' = R [w]x,   v' = R a + g_W,   p' = v,   b_g' = n_wg,   b_a' = n_wa,   g_W = (0, 0, -g).

Between two samples (dt) the rate is the mid-step mean (rotation exp of it: exact for a
constant rate), the specific force is linear in time, and RK4 on (v, p) is Simpson's rule.
``Phi`` is the exact Jacobian of that discrete step (docs/methods.md §9.2), with the
orientation/velocity/position blocks written from the step's end points so that first-estimate
Jacobians (Li & Mourikis 2013) keep the 4-dim unobservable subspace exact.

Cost: the per-sample arrays (rotations, increments, Jacobians) are batched; the loop over the
samples between two frames does one 3x3 product (the rotation chain) per sample, and the
transitions and noises are composed pairwise in log2(n) batched levels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavtool.errors import BadInput
from mavtool.geometry import FloatArray, skew
from mavtool.lie import so3_exp, so3_right_jacobian
from mavtool.vio.params import ImuParams
from mavtool.vio.state import BA, BG, IMU_DIM, THETA, ImuState
from mavtool.vio.state import P as POS
from mavtool.vio.state import V as VEL

NOISE_DIM = 12  # (n_g, n_wg, n_a, n_wa)


def gravity(params: ImuParams) -> FloatArray:
    """g_W (3,), m/s^2."""
    return np.array([0.0, 0.0, -params.gravity])


def noise_density(params: ImuParams) -> FloatArray:
    """Q_c (12, 12): continuous noise spectral densities of (n_g, n_wg, n_a, n_wa)."""
    d = np.repeat([params.gyro_white, params.gyro_walk, params.accel_white, params.accel_walk], 3) ** 2
    return np.diag(d)


def continuous_jacobians(x: ImuState, w_m: FloatArray, a_m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """F (15, 15) and G (15, 12) of the error dynamics dx' = F dx + G n at ``x`` and inputs w_m, a_m."""
    w = np.asarray(w_m, dtype=np.float64) - x.b_g
    a = np.asarray(a_m, dtype=np.float64) - x.b_a
    F = np.zeros((IMU_DIM, IMU_DIM))
    F[THETA, THETA] = -skew(w)
    F[THETA, BG] = -np.eye(3)
    F[VEL, THETA] = -x.R @ skew(a)
    F[VEL, BA] = -x.R
    F[POS, VEL] = np.eye(3)
    G = np.zeros((IMU_DIM, NOISE_DIM))
    G[THETA, 0:3] = -np.eye(3)
    G[BG, 3:6] = np.eye(3)
    G[VEL, 6:9] = -x.R
    G[BA, 9:12] = np.eye(3)
    return F, G


@dataclass(frozen=True)
class ImuSamples:
    """IMU samples: stamps t (n,) s increasing, rates w (n, 3) rad/s, specific forces a (n, 3) m/s^2."""

    t: FloatArray
    w: FloatArray
    a: FloatArray

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=np.float64)
        if t.size < 2 or np.any(np.diff(t) <= 0):
            raise BadInput(None, "IMU stamps must be increasing (at least two samples)")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "w", np.asarray(self.w, dtype=np.float64))
        object.__setattr__(self, "a", np.asarray(self.a, dtype=np.float64))

    def between(self, t0: float, t1: float) -> ImuSamples:
        """The nodes t0, the samples strictly inside (t0, t1), t1; inputs at t0, t1 interpolated.

        Cost: the samples of [t0, t1] only (two binary searches), not the whole record."""
        t = self.t
        if t1 < t0 or t0 < t[0] or t1 > t[-1]:
            raise BadInput(None, f"IMU samples [{t[0]:.6f}, {t[-1]:.6f}] s do not cover [{t0:.6f}, {t1:.6f}] s")
        lo = max(int(np.searchsorted(t, t0, side="right")) - 1, 0)
        hi = min(int(np.searchsorted(t, t1, side="left")) + 1, t.size)
        ts, ws, As = t[lo:hi], self.w[lo:hi], self.a[lo:hi]
        inside = (ts > t0) & (ts < t1)
        tn = np.concatenate([[t0], ts[inside], [t1]]) if t1 > t0 else np.array([t0])

        def at(x: FloatArray) -> FloatArray:
            return np.stack([np.interp(tn, ts, x[:, j]) for j in range(3)], axis=1)

        return ImuSamples.__new__(ImuSamples)._init(tn, at(ws), at(As))

    def _init(self, t: FloatArray, w: FloatArray, a: FloatArray) -> ImuSamples:
        """Fill a new instance without the increasing-stamps check (nodes of a checked record)."""
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "w", w)
        object.__setattr__(self, "a", a)
        return self


@dataclass(frozen=True)
class Propagation:
    """Result over [x.t, t1]: the end state, the transition Phi (15, 15) and noise Q_d (15, 15)."""

    state: ImuState
    Phi: FloatArray
    Q_d: FloatArray


@dataclass(frozen=True)
class _Steps:
    dt: FloatArray  # (n,)
    R: FloatArray  # (n + 1, 3, 3)
    v: FloatArray  # (n + 1, 3)
    p: FloatArray  # (n + 1, 3)
    E: FloatArray  # (n, 3, 3) step rotation
    Eh: FloatArray  # (n, 3, 3) half-step rotation
    wdt: FloatArray  # (n, 3) rotation vector of the step
    am: FloatArray  # (n, 3) mid-step specific force
    a1: FloatArray  # (n, 3) end specific force
    dv: FloatArray  # (n, 3) body-frame velocity increment
    dp: FloatArray  # (n, 3) body-frame position increment


def _integrate(x: ImuState, s: ImuSamples, g: FloatArray) -> _Steps:
    dt = np.diff(s.t)
    w = 0.5 * (s.w[:-1] + s.w[1:]) - x.b_g
    a0 = s.a[:-1] - x.b_a
    a1 = s.a[1:] - x.b_a
    am = 0.5 * (a0 + a1)
    wdt = w * dt[:, None]
    E = so3_exp(wdt)
    Eh = so3_exp(0.5 * wdt)
    Eh_am = np.einsum("nij,nj->ni", Eh, am)
    dv = dt[:, None] / 6.0 * (a0 + 4.0 * Eh_am + np.einsum("nij,nj->ni", E, a1))
    dp = (dt * dt)[:, None] / 6.0 * (a0 + 2.0 * Eh_am)
    R = np.empty((dt.size + 1, 3, 3))
    R[0] = x.R
    for k in range(dt.size):
        R[k + 1] = R[k] @ E[k]
    dv_W = np.einsum("nij,nj->ni", R[:-1], dv) + g * dt[:, None]
    v = np.vstack([x.v, x.v + np.cumsum(dv_W, axis=0)])
    dp_W = v[:-1] * dt[:, None] + np.einsum("nij,nj->ni", R[:-1], dp) + 0.5 * g * (dt * dt)[:, None]
    p = np.vstack([x.p, x.p + np.cumsum(dp_W, axis=0)])
    return _Steps(dt, R, v, p, E, Eh, wdt, am, a1, dv, dp)


def integrate(x: ImuState, samples: ImuSamples, t1: float, params: ImuParams) -> ImuState:
    """The nominal state at t1 (s) from ``x`` at x.t by RK4 on ``samples`` (biases held)."""
    st = _integrate(x, samples.between(x.t, t1), gravity(params))
    return ImuState(t1, st.R[-1], x.b_g, st.v[-1], x.b_a, st.p[-1])


def _step_jacobians(st: _Steps) -> FloatArray:
    n = st.dt.size
    dt = st.dt[:, None, None]
    h = 0.5 * dt
    I3 = np.eye(3)
    Rk = st.R[:-1]
    Jh = so3_right_jacobian(0.5 * st.wdt)
    J1 = so3_right_jacobian(st.wdt)
    EhAmJ = st.Eh @ skew(st.am) @ Jh * h
    Phi = np.broadcast_to(np.eye(IMU_DIM), (n, IMU_DIM, IMU_DIM)).copy()
    Phi[:, THETA, THETA] = np.swapaxes(st.E, -1, -2)
    Phi[:, THETA, BG] = -J1 * dt
    Phi[:, VEL, THETA] = -Rk @ skew(st.dv)
    Phi[:, VEL, BG] = Rk @ (dt / 6.0 * (4.0 * EhAmJ + st.E @ skew(st.a1) @ J1 * dt))
    Phi[:, VEL, BA] = -Rk @ (dt / 6.0 * (I3 + 4.0 * st.Eh + st.E))
    Phi[:, POS, THETA] = -Rk @ skew(st.dp)
    Phi[:, POS, BG] = Rk @ (dt * dt / 6.0 * 2.0 * EhAmJ)
    Phi[:, POS, VEL] = I3 * dt
    Phi[:, POS, BA] = -Rk @ (dt * dt / 6.0 * (I3 + 2.0 * st.Eh))
    return Phi


def _first_estimate_blocks(Phi0: FloatArray, fe: ImuState, st: _Steps, g: FloatArray) -> None:
    """Orientation columns of the first step from the first estimate at its start (FEJ)."""
    dt = st.dt[0]
    Phi0[THETA, THETA] = st.R[1].T @ fe.R
    Phi0[VEL, THETA] = -skew(st.v[1] - fe.v - g * dt) @ fe.R
    Phi0[POS, THETA] = -skew(st.p[1] - fe.p - fe.v * dt - 0.5 * g * dt * dt) @ fe.R


def propagate(
    x: ImuState, samples: ImuSamples, t1: float, params: ImuParams, first: ImuState | None = None
) -> Propagation:
    """Propagate ``x`` from x.t to t1 (s): end state, Phi and Q_d of the 15-dim IMU error.

    ``first``: the first estimate of the state at x.t (the value it had when it was first
    propagated to, before any update), used for the orientation/velocity/position columns of
    the transition (first-estimate Jacobians); None uses ``x`` itself.
    Q_d: trapezoidal rule per step, Q_d,k = (Phi_k D Phi_k^T + D) dt / 2 with
    D = G Q_c G^T = diag(N_g^2, K_g^2, N_a^2, K_a^2, 0) (each times I3; G's -R drops out).
    """
    g = gravity(params)
    s = samples.between(x.t, t1)
    st = _integrate(x, s, g)
    end = ImuState(t1, st.R[-1], x.b_g, st.v[-1], x.b_a, st.p[-1])
    if st.dt.size == 0:
        return Propagation(end, np.eye(IMU_DIM), np.zeros((IMU_DIM, IMU_DIM)))
    Phis = _step_jacobians(st)
    _first_estimate_blocks(Phis[0], first if first is not None else x, st, g)
    D = np.zeros((IMU_DIM, IMU_DIM))
    D[:12, :12] = noise_density(params)
    Qs = 0.5 * (Phis @ D @ np.swapaxes(Phis, -1, -2) + D) * st.dt[:, None, None]
    Phi, Q = _compose(Phis, Qs)
    return Propagation(end, Phi, 0.5 * (Q + Q.T))


def _compose(Phis: FloatArray, Qs: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The steps' (Phi_k, Q_k), first to last, as one: Phi = Phi_n ... Phi_1 and
    Q = sum_k (Phi_n ... Phi_k+1) Q_k (...)^T. Composing neighbours pairwise, (Phi_b, Q_b) after
    (Phi_a, Q_a) = (Phi_b Phi_a, Phi_b Q_a Phi_b^T + Q_b), is associative: log2(n) batched levels
    instead of n products."""
    while Phis.shape[0] > 1:
        m = Phis.shape[0] // 2
        a, b = slice(0, 2 * m, 2), slice(1, 2 * m, 2)
        Pb = Phis[b]
        P2 = Pb @ Phis[a]
        Q2 = Pb @ Qs[a] @ np.swapaxes(Pb, -1, -2) + Qs[b]
        if Phis.shape[0] % 2:
            P2 = np.concatenate([P2, Phis[-1:]])
            Q2 = np.concatenate([Q2, Qs[-1:]])
        Phis, Qs = P2, Q2
    return Phis[0], Qs[0]


def propagate_covariance(P_full: FloatArray, Phi: FloatArray, Q_d: FloatArray) -> FloatArray:
    """P <- Phi P Phi^T + Q_d on the IMU block, P_IC <- Phi P_IC on the clone cross terms."""
    P_full = np.asarray(P_full, dtype=np.float64)
    out = P_full.copy()
    n = IMU_DIM
    out[:n, :n] = Phi @ P_full[:n, :n] @ Phi.T + Q_d
    out[:n, n:] = Phi @ P_full[:n, n:]
    out[n:, :n] = out[:n, n:].T
    return 0.5 * (out + out.T)
