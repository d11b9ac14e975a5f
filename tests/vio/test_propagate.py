"""IMU propagation: Jacobians vs numerical differentiation, accuracy, covariance, null space."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from mavtool.errors import BadInput
from mavtool.vio.params import ImuParams
from mavtool.vio.propagate import ImuSamples, continuous_jacobians, integrate, propagate, propagate_covariance
from mavtool.vio.state import ImuState, boxminus, boxplus

G_W = np.array([0.0, 0.0, -9.81])
PRM = ImuParams()


def _exp(phi: np.ndarray) -> np.ndarray:
    return Rotation.from_rotvec(phi).as_matrix()


def _log(R: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(R).as_rotvec()


def _err(y: ImuState, x: ImuState) -> np.ndarray:
    return np.concatenate([_log(x.R.T @ y.R), y.b_g - x.b_g, y.v - x.v, y.b_a - x.b_a, y.p - x.p])


def _state() -> ImuState:
    return ImuState(0.0, _exp(np.array([0.3, -0.2, 1.0])), [0.01, -0.02, 0.005], [1.0, -0.5, 0.2], [0.1, 0.05, -0.08], [2.0, 1.0, 0.5])


def _move(x: ImuState, h: float, w_m: np.ndarray, a_m: np.ndarray, n: np.ndarray) -> ImuState:
    """x moved by h along the true vector field (R' = R[w]x, v' = R a + g, p' = v, b' = n_w)."""
    w = w_m - x.b_g - n[0:3]
    a = a_m - x.b_a - n[6:9]
    return ImuState(x.t + h, x.R @ _exp(w * h), x.b_g + n[3:6] * h, x.v + (x.R @ a + G_W) * h, x.b_a + n[9:12] * h, x.p + x.v * h)


def _err_rate(x: ImuState, dx: np.ndarray, n: np.ndarray, w_m: np.ndarray, a_m: np.ndarray, h: float = 1e-4) -> np.ndarray:
    xt = boxplus(x, dx)
    z = np.zeros(12)
    fwd = _err(_move(xt, h, w_m, a_m, n), _move(x, h, w_m, a_m, z))
    bwd = _err(_move(xt, -h, w_m, a_m, n), _move(x, -h, w_m, a_m, z))
    return (fwd - bwd) / (2 * h)


def test_F_and_G_against_numerical_differentiation() -> None:
    x = _state()
    w_m, a_m = np.array([0.4, -0.3, 0.9]), np.array([0.5, 9.0, 3.0])
    F, G = continuous_jacobians(x, w_m, a_m)
    eps = 1e-4
    Fn = np.zeros((15, 15))
    for j in range(15):
        e = np.zeros(15)
        e[j] = eps
        Fn[:, j] = (_err_rate(x, e, np.zeros(12), w_m, a_m) - _err_rate(x, -e, np.zeros(12), w_m, a_m)) / (2 * eps)
    Gn = np.zeros((15, 12))
    for j in range(12):
        e = np.zeros(12)
        e[j] = eps
        Gn[:, j] = (_err_rate(x, np.zeros(15), e, w_m, a_m) - _err_rate(x, np.zeros(15), -e, w_m, a_m)) / (2 * eps)
    np.testing.assert_allclose(F, Fn, atol=1e-5)
    np.testing.assert_allclose(G, Gn, atol=1e-5)


def _constant(w_m: np.ndarray, a_m: np.ndarray, t1: float, n: int) -> ImuSamples:
    t = np.linspace(0.0, t1, n + 1)
    return ImuSamples(t, np.tile(w_m, (n + 1, 1)), np.tile(a_m, (n + 1, 1)))


def test_Phi_equals_expm_for_constant_F() -> None:
    x = _state()
    w_m = x.b_g.copy()  # no rotation: F is constant over the interval
    a_m = np.array([0.3, -1.0, 9.5])
    dt = 0.1
    res = propagate(x, _constant(w_m, a_m, dt, 7), dt, PRM)
    F, _ = continuous_jacobians(x, w_m, a_m)
    np.testing.assert_allclose(res.Phi, expm(F * dt), atol=1e-12)


def test_Phi_matches_the_time_varying_transition_when_rotating() -> None:
    x = _state()
    w_m, a_m = np.array([0.5, -0.7, 1.2]), np.array([0.3, -1.0, 9.5])
    dt = 0.05
    res = propagate(x, _constant(w_m, a_m, dt, 10), dt, PRM)
    # reference: product of expm(F(t) h) over 2000 substeps along the exact rotation
    m = 2000
    h = dt / m
    Phi = np.eye(15)
    w = w_m - x.b_g
    for i in range(m):
        xi = ImuState(0.0, x.R @ _exp(w * (i + 0.5) * h), x.b_g, x.v, x.b_a, x.p)
        F, _ = continuous_jacobians(xi, w_m, a_m)
        Phi = expm(F * h) @ Phi
    np.testing.assert_allclose(res.Phi, Phi, atol=1e-7)


def test_one_step_Phi_against_numerical_differentiation_of_the_rk4_step() -> None:
    x = _state()
    dt = 0.005
    s = ImuSamples(np.array([0.0, dt]), np.array([[0.3, -0.4, 0.8], [0.35, -0.3, 0.7]]), np.array([[0.5, 9.0, 3.0], [0.7, 8.6, 3.2]]))
    Phi = propagate(x, s, dt, PRM).Phi
    y = integrate(x, s, dt, PRM)
    eps = 1e-6
    Pn = np.zeros((15, 15))
    for j in range(15):
        e = np.zeros(15)
        e[j] = eps
        Pn[:, j] = (_err(integrate(boxplus(x, e), s, dt, PRM), y) - _err(integrate(boxplus(x, -e), s, dt, PRM), y)) / (2 * eps)
    np.testing.assert_allclose(Phi, Pn, atol=1e-8)


def _closed_form(rate: float, T: float = 1.0) -> tuple[ImuState, ImuSamples, ImuState]:
    """Constant body rate w and p(t) = (sin t, cos 2t, t^2 / 2): exact samples and end state."""
    w = np.array([0.2, -0.3, 0.5])
    t = np.arange(round(T * rate) + 1) / rate

    def pos(t: np.ndarray) -> np.ndarray:
        return np.stack([np.sin(t), np.cos(2 * t), 0.5 * t * t], axis=-1)

    def vel(t: np.ndarray) -> np.ndarray:
        return np.stack([np.cos(t), -2 * np.sin(2 * t), t], axis=-1)

    def acc(t: np.ndarray) -> np.ndarray:
        return np.stack([-np.sin(t), -4 * np.cos(2 * t), np.ones_like(t)], axis=-1)

    R0 = _exp(np.array([0.1, 0.2, -0.3]))
    R = R0 @ Rotation.from_rotvec(np.outer(t, w)).as_matrix()
    a_m = np.einsum("nji,nj->ni", R, acc(t) - G_W)
    x0 = ImuState(0.0, R0, np.zeros(3), vel(t[:1])[0], np.zeros(3), pos(t[:1])[0])
    x1 = ImuState(T, R[-1], np.zeros(3), vel(t[-1:])[0], np.zeros(3), pos(t[-1:])[0])
    return x0, ImuSamples(t, np.tile(w, (t.size, 1)), a_m), x1


def test_propagation_accuracy_on_a_closed_form_trajectory() -> None:
    errs = {}
    for rate in (100.0, 200.0):
        x0, s, x1 = _closed_form(rate)
        y = integrate(x0, s, 1.0, PRM)
        errs[rate] = np.linalg.norm(y.p - x1.p)
        np.testing.assert_allclose(_log(x1.R.T @ y.R), 0.0, atol=1e-12)  # constant rate: exact
    # second order: samples carry no mid-step specific force (linear interpolation):
    # v error ~ dt^2 |a''| t / 12, p error ~ dt^2 max|a''| T^2 / 24 = 1.7e-5 m at 200 Hz, |a''| <= 16 m/s^4
    assert errs[200.0] < 3e-5
    assert 3.0 < errs[100.0] / errs[200.0] < 5.0


def test_rotation_accuracy_with_a_varying_rate() -> None:
    # fixed body axis n, angle sin(3 t): R(t) = R0 Exp(n sin 3t), body rate w(t) = 3 cos(3t) n
    n_ax = np.array([0.6, 0.0, 0.8])
    t = np.arange(201) / 200.0
    w = np.outer(3 * np.cos(3 * t), n_ax)
    x0 = ImuState(0.0, np.eye(3))
    y = integrate(x0, ImuSamples(t, w, np.tile([0.0, 0.0, 9.81], (t.size, 1))), 1.0, PRM)
    # mid-step (trapezoidal) rate, second order: error <= dt^2 T max|d2w/dt2| / 12 = 2.25e-5 * 27 / 12
    err = np.linalg.norm(_log(_exp(n_ax * np.sin(3.0)).T @ y.R))
    assert err < 5.1e-5


def test_covariance_matches_monte_carlo() -> None:
    rng = np.random.default_rng(7)
    prm = ImuParams(gyro_white=2e-3, gyro_walk=1e-3, accel_white=2e-2, accel_walk=1e-2)
    rate, T, runs = 200.0, 1.0, 500
    x0, clean, _ = _closed_form(rate, T)
    x0 = ImuState(0.0, x0.R, [0.01, -0.02, 0.01], x0.v, [0.05, -0.03, 0.02], x0.p)
    P0 = np.diag(np.repeat([1e-4, 1e-6, 1e-4, 1e-4, 1e-4], 3))
    n, dt = clean.t.size, 1.0 / rate
    L = np.linalg.cholesky(P0)
    errs = np.empty((runs, 15))
    for r in range(runs):
        d0 = L @ rng.normal(size=15)
        xt0 = boxplus(x0, d0)  # true initial state, biases included
        bg = xt0.b_g + np.cumsum(np.vstack([np.zeros(3), rng.normal(size=(n - 1, 3)) * prm.gyro_walk * np.sqrt(dt)]), axis=0)
        ba = xt0.b_a + np.cumsum(np.vstack([np.zeros(3), rng.normal(size=(n - 1, 3)) * prm.accel_walk * np.sqrt(dt)]), axis=0)
        w_m = clean.w + bg + rng.normal(size=(n, 3)) * prm.gyro_white / np.sqrt(dt)
        a_m = clean.a + ba + rng.normal(size=(n, 3)) * prm.accel_white / np.sqrt(dt)
        # truth with the true initial error: propagate the error-free truth from boxplus
        true_start = ImuState(0.0, xt0.R, np.zeros(3), xt0.v, np.zeros(3), xt0.p)
        t_end = integrate(true_start, clean, T, prm)
        t_end = ImuState(T, t_end.R, bg[-1], t_end.v, ba[-1], t_end.p)
        est = integrate(x0, ImuSamples(clean.t, w_m, a_m), T, prm)
        errs[r] = boxminus(t_end, est)
    res = propagate(x0, clean, T, prm)
    P = res.Phi @ P0 @ res.Phi.T + res.Q_d
    nees = np.einsum("ri,ij,rj->r", errs, np.linalg.inv(P), errs)
    # mean NEES of 500 runs of a 15-dim Gaussian: 15 +- 3 sqrt(2 * 15 / 500) (3 sigma)
    assert abs(nees.mean() - 15.0) < 3 * np.sqrt(30.0 / runs)
    # every sample variance over its predicted one inside the 99.9 % two-sided chi-square band
    dof = runs - 1
    lo, hi = chi2.ppf(0.0005, dof) / dof, chi2.ppf(0.9995, dof) / dof
    ratio = errs.var(axis=0, ddof=1) / np.diag(P)
    assert np.all((ratio > lo) & (ratio < hi)), ratio


def _null_space(x: ImuState) -> np.ndarray:
    """Columns: global translation x, y, z and yaw about g, each as the derivative of the
    nonlinear action on the state (numerical: applied to x, mapped back with boxminus)."""
    N = np.zeros((15, 4))
    eps = 1e-6
    for j in range(3):
        d = np.zeros(3)
        d[j] = eps
        N[:, j] = (_err(ImuState(x.t, x.R, x.b_g, x.v, x.b_a, x.p + d), x) - _err(ImuState(x.t, x.R, x.b_g, x.v, x.b_a, x.p - d), x)) / (2 * eps)
    cols = []
    for s in (eps, -eps):
        Rz = _exp(np.array([0.0, 0.0, s]))
        cols.append(_err(ImuState(x.t, Rz @ x.R, x.b_g, Rz @ x.v, x.b_a, Rz @ x.p), x))
    N[:, 3] = (cols[0] - cols[1]) / (2 * eps)
    return N


def test_first_estimate_Phi_maps_the_unobservable_subspace() -> None:
    rng = np.random.default_rng(3)
    for w_m, a_m in ((np.zeros(3), np.array([0.0, 0.0, 9.81])), (np.array([0.2, -0.1, 0.4]), np.array([0.5, 0.2, 9.9]))):
        x = ImuState(0.0, np.eye(3), [0.0, 0.0, 0.0], [0.5, 0.2, 0.0], [0.0, 0.0, 0.0], [1.0, 2.0, 0.0])
        s = _constant(w_m, a_m, 1.0, 200)
        first = x
        N_first = _null_space(x)
        for k in range(4):
            t1 = 0.25 * (k + 1)
            res = propagate(x, s, t1, PRM, first=first)
            N_next = _null_space(res.state)
            # as the nonlinear system: Phi N(first estimate at t_k) = N(first estimate at t_k+1)
            np.testing.assert_allclose(res.Phi @ N_first, N_next, atol=1e-9)
            first, N_first = res.state, N_next
            # an "update" moves the estimate, not the first estimate
            x = boxplus(res.state, rng.normal(size=15) * 1e-2)


def test_clone_cross_covariance_follows_the_imu_block() -> None:
    rng = np.random.default_rng(5)
    A = rng.normal(size=(27, 27))
    P = A @ A.T
    res = propagate(_state(), _constant(np.array([0.1, 0.2, 0.3]), np.array([0.0, 1.0, 9.8]), 0.05, 10), 0.05, PRM)
    # the clones do not move: the full transition is blockdiag(Phi, I), noise on the IMU only
    T = np.eye(27)
    T[:15, :15] = res.Phi
    Q = np.zeros((27, 27))
    Q[:15, :15] = res.Q_d
    np.testing.assert_allclose(propagate_covariance(P, res.Phi, res.Q_d), T @ P @ T.T + Q, atol=1e-10)


def test_two_intervals_compose_to_one() -> None:
    s = _constant(np.array([0.3, -0.2, 0.5]), np.array([0.4, 0.1, 9.7]), 0.2, 40)
    x = _state()
    a = propagate(x, s, 0.0875, PRM)  # between samples: the inputs are interpolated there
    b = propagate(a.state, s, 0.2, PRM)
    whole = propagate(x, s, 0.2, PRM)
    np.testing.assert_allclose(b.state.p, whole.state.p, atol=1e-12)
    np.testing.assert_allclose(b.Phi @ a.Phi, whole.Phi, atol=1e-9)


def test_samples_that_do_not_cover_the_interval_are_bad_input() -> None:
    s = _constant(np.zeros(3), np.array([0.0, 0.0, 9.81]), 0.1, 20)
    with pytest.raises(BadInput, match="do not cover"):
        propagate(_state(), s, 0.2, PRM)
    with pytest.raises(BadInput, match="increasing"):  # checked once, where the record is built
        ImuSamples(s.t[::-1].copy(), s.w, s.a)


def test_Q_d_against_van_loan_for_constant_F() -> None:
    x = _state()
    w_m, a_m, dt = x.b_g.copy(), np.array([0.3, -1.0, 9.5]), 0.05
    res = propagate(x, _constant(w_m, a_m, dt, 10), dt, PRM)
    F, G = continuous_jacobians(x, w_m, a_m)
    Qc = np.diag(np.repeat([PRM.gyro_white, PRM.gyro_walk, PRM.accel_white, PRM.accel_walk], 3) ** 2)
    # Van Loan (1978): expm([[-F, G Qc G^T], [0, F^T]] dt) = [[., M12], [0, M22]], Q_d = M22^T M12
    A = np.zeros((30, 30))
    A[:15, :15], A[:15, 15:], A[15:, 15:] = -F, G @ Qc @ G.T, F.T
    B = expm(A * dt)
    Q_vl = B[15:, 15:].T @ B[:15, 15:]
    # trapezoid per 5 ms step: relative error O(dt^2 |F|^2) ~ 1e-5
    np.testing.assert_allclose(res.Q_d, Q_vl, atol=1e-4 * np.abs(Q_vl).max())
