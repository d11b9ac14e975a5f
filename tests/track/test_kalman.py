"""The tracker's Kalman filter against its model: Q in closed form, and a two-sided NEES test.

Q is checked against two derivations written here: the closed form of the white-acceleration
constant-velocity model with a random-walk size, and Van Loan's matrix exponential of the
continuous model (the integral of F(tau) G Qc G^T F(tau)^T over one step, no formula at all).
The NEES test runs the tracker on targets drawn from that same model: its averaged normalised
state error must lie inside the chi-square interval, from both sides (an over-cautious filter,
P too large, fails as an over-confident one does).
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.linalg import expm
from scipy.stats import chi2

from mavtool.track import kalman
from mavtool.track.params import TrackParams
from mavtool.track.tracker import Tracker

FloatArray = NDArray[np.float64]


def closed_form_q(dt: float, q: float, q_s: float) -> FloatArray:
    """q [[dt^3/3 I, dt^2/2 I], [dt^2/2 I, dt I]] on (p, v), q_s dt I on s."""
    eye = np.eye(3)
    Q = np.zeros((9, 9))
    Q[:6, :6] = q * np.block([[dt**3 / 3 * eye, dt**2 / 2 * eye], [dt**2 / 2 * eye, dt * eye]])
    Q[6:, 6:] = q_s * dt * eye
    return Q


def van_loan_q(dt: float, q: float, q_s: float) -> tuple[FloatArray, FloatArray]:
    """F and Q of the continuous model dp = v dt, dv = dW_a (density q), ds = dW_s (density q_s):
    expm([[-A, Qc], [0, A^T]] dt) = [[., F^-1 Q], [0, F^T]] (Van Loan 1978)."""
    A = np.zeros((9, 9))
    A[:3, 3:6] = np.eye(3)
    Qc = np.diag([0.0] * 3 + [q] * 3 + [q_s] * 3)
    M = np.zeros((18, 18))
    M[:9, :9] = -A
    M[:9, 9:] = Qc
    M[9:, 9:] = A.T
    E = expm(M * dt)
    F = E[9:, 9:].T
    return F, F @ E[:9, 9:]


@pytest.mark.parametrize("dt", [1 / 60, 0.1, 0.7, 2.5])
@pytest.mark.parametrize(("q", "q_s"), [(5.0, 0.02), (0.3, 1.0)])
def test_process_noise_is_the_closed_form(dt: float, q: float, q_s: float) -> None:
    F, Q = van_loan_q(dt, q, q_s)
    np.testing.assert_allclose(closed_form_q(dt, q, q_s), Q, rtol=1e-9, atol=1e-15)  # the derivation
    np.testing.assert_allclose(kalman.process_noise(dt, q, q_s), Q, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(kalman.transition(dt), F, rtol=1e-12, atol=1e-15)
    # and through the prediction: P' = F P F^T + Q
    P = np.eye(9)[None] * 0.3
    _, P_new = kalman.predict(np.zeros((1, 9)), P, dt, q, q_s)
    np.testing.assert_allclose(P_new[0], F @ P[0] @ F.T + Q, rtol=1e-9, atol=1e-15)


def test_nees_lies_in_its_chi_square_interval() -> None:
    """N independent runs of a target that moves and grows as the filter's model says (white
    acceleration q, size random walk q_s, the track's initial uncertainty), measured with
    noise R every frame. The averaged NEES over the N runs at a checkpoint, of the 9-D state,
    is chi2(9 N) / N distributed for a consistent filter: two-sided 99.9 % interval."""
    n_runs, frames, dt = 100, 61, 1 / 30
    q, q_s, sigma, sigma_s = 1.0, 1e-3, 0.05, 0.02
    # gate wide enough that the one target is always associated
    par = TrackParams(accel_psd=q, size_psd=q_s, gate_prob=1 - 1e-12, max_distance=1e9)
    rng = np.random.default_rng(21)
    R_p, R_s = sigma**2 * np.eye(3), sigma_s**2 * np.eye(3)
    Q = closed_form_q(dt, q, q_s)
    L_Q = np.linalg.cholesky(Q)
    F = np.eye(9)
    F[:3, 3:6] = dt * np.eye(3)
    # true states: the tracker starts from the first measurement with v = 0 +- init_sigma_v
    x = np.zeros((n_runs, 9))
    x[:, :3] = rng.uniform([2, -2, 0.5], [4, 2, 1.2], (n_runs, 3))
    x[:, 3:6] = rng.normal(0, par.init_sigma_v, (n_runs, 3))
    x[:, 6:] = [0.5, 0.5, 1.8]
    trackers = [Tracker(par) for _ in range(n_runs)]
    checkpoints = {1, 10, 30, 60}
    nees_mean = {}
    for k in range(frames):
        if k:
            x = x @ F.T + rng.normal(size=(n_runs, 9)) @ L_Q.T
        z_p = x[:, :3] + rng.normal(0, sigma, (n_runs, 3))
        z_s = x[:, 6:] + rng.normal(0, sigma_s, (n_runs, 3))
        nees = []
        for i, tr in enumerate(trackers):
            tracks = tr.step(k * dt, z_p[i][None], z_s[i][None], R_p[None], R_s[None])
            assert len(tracks) == 1 and tracks[0].id == 0
            e = tracks[0].x - x[i]
            nees.append(float(e @ np.linalg.solve(tracks[0].P, e)))
        if k in checkpoints:
            nees_mean[k] = float(np.mean(nees))
    lo, hi = chi2.ppf([0.0005, 0.9995], 9 * n_runs) / n_runs
    assert lo > 7.5 and hi < 10.6  # about 9 +- 1.5
    for k, eps in nees_mean.items():
        assert lo <= eps <= hi, (k, eps, (lo, hi))
