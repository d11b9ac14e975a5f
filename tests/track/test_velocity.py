"""IMM velocity estimator (mavtool.track.velocity): closed forms and a synthetic manoeuvre."""

from __future__ import annotations

import numpy as np

from mavtool.track import kalman
from mavtool.track.params import TrackParams
from mavtool.track.tracker import Tracker
from mavtool.track.velocity import ImmBank, ImmModels, combine, two_model


def test_two_state_transition_matches_closed_form() -> None:
    a, b, dt = 0.5, 2.0, 0.3  # rates 0->1 and 1->0, 1/s
    Pi = ImmModels((1.0, 10.0), ((0.0, a), (b, 0.0)), (0.8, 0.2), 0.05).transition(dt)
    e = np.exp(-(a + b) * dt)
    expected = np.array([[(b + a * e) / (a + b), a * (1 - e) / (a + b)], [b * (1 - e) / (a + b), (a + b * e) / (a + b)]])
    np.testing.assert_allclose(Pi, expected, rtol=1e-12)
    # Chapman-Kolmogorov
    m = ImmModels((1.0, 10.0), ((0.0, a), (b, 0.0)), (0.8, 0.2), 0.05)
    np.testing.assert_allclose(m.transition(0.1) @ m.transition(0.2), Pi, rtol=1e-12)


def test_combine_is_the_mixture_moments() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=(2, 9))
    A = rng.normal(size=(2, 9, 9))
    P = A @ np.swapaxes(A, -1, -2) + np.eye(9)
    w = np.array([0.3, 0.7])
    xm, Pm = combine(x, P, w)
    # sample moments of the mixture
    n = 400_000
    k = rng.random(n) < w[0]
    L = np.linalg.cholesky(P)
    s = np.where(k[:, None], x[0] + rng.normal(size=(n, 9)) @ L[0].T, x[1] + rng.normal(size=(n, 9)) @ L[1].T)
    np.testing.assert_allclose(xm, s.mean(axis=0), atol=0.03)
    np.testing.assert_allclose(Pm, np.cov(s.T), atol=0.25)
    # 1-D closed form of the first element
    assert np.isclose(Pm[0, 0], sum(w[j] * (P[j, 0, 0] + (x[j, 0] - xm[0]) ** 2) for j in range(2)))


def test_one_model_imm_is_the_cv_kalman_filter() -> None:
    rng = np.random.default_rng(2)
    q, qs = 2.0, 0.05
    bank = ImmBank(ImmModels((q,), ((0.0,),), (1.0,), qs))
    x = np.zeros((1, 9))
    x[0, 6:] = 0.8
    P = np.eye(9)[None] * 0.5
    bank.spawn(x, P)
    R = np.eye(6)[None] * 0.01
    for _ in range(20):
        xb, Pb = bank.predict(1 / 60)
        x, P = kalman.predict(x, P, 1 / 60, q, qs)
        np.testing.assert_allclose(xb, x, atol=1e-12)
        z = rng.normal(size=(1, 6))
        xb, Pb = bank.update(np.array([0]), z, R)
        x, P = kalman.update_many(x, P, z, R)
        np.testing.assert_allclose(xb, x, atol=1e-10)
        np.testing.assert_allclose(Pb, P, atol=1e-10)


def _track_1d(models: ImmModels, t: np.ndarray, z1: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """IMM velocity along x and manoeuvre-model probability for position measurements z1 (m)."""
    bank = ImmBank(models)
    x0 = np.zeros((1, 9))
    x0[0, 0] = z1[0]
    x0[0, 6:] = 0.8
    bank.spawn(x0, np.diag([sigma**2] * 3 + [1.5**2] * 3 + [0.01] * 3)[None])
    R = np.diag([sigma**2] * 3 + [0.01] * 3)[None]
    vx, mu = [], []
    for k in range(len(t)):
        if k:
            bank.predict(t[k] - t[k - 1])
        x, _ = bank.update(np.array([0]), np.array([[z1[k], 0.0, 0.0, 0.8, 0.8, 0.8]]), R)
        vx.append(x[0, 3])
        mu.append(bank.mu[0, -1])
    return np.asarray(vx), np.asarray(mu)


def _walk(accel: np.ndarray, dt: float, seed: int, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Velocity (m/s, starting at 1.2) and noisy positions (m) of a 1-D walk with accelerations ``accel``."""
    v = 1.2 + np.concatenate([[0.0], np.cumsum(0.5 * (accel[1:] + accel[:-1]) * dt)])
    p = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt)])
    return v, p + np.random.default_rng(seed).normal(0.0, sigma, len(v))


def test_imm_follows_a_reversal_better_than_either_cv_filter() -> None:
    # 10 Hz, 2 cm noise; the walker reverses from +1.2 to -1.2 m/s within 0.4 s at t = 3 s
    dt, sigma = 0.1, 0.02
    t = np.arange(0.0, 6.0, dt)
    accel = np.where((t >= 3.0) & (t < 3.4), -6.0, 0.0)
    imm = two_model(0.2, 50.0, 2.0, 0.5, 0.05)
    single = {"quiet": ImmModels((0.2,), ((0.0,),), (1.0,), 0.05), "loud": ImmModels((50.0,), ((0.0,),), (1.0,), 0.05)}
    errs: dict[str, list[float]] = {"imm": [], "quiet": [], "loud": []}
    for seed in range(5):
        v, z = _walk(accel, dt, seed, sigma)
        for name, m in (("imm", imm), *single.items()):
            vx, _ = _track_1d(m, t, z, sigma)
            errs[name].append(float(np.abs(vx - v)[t > 1.0].mean()))
    e = {k: float(np.mean(x)) for k, x in errs.items()}
    assert e["imm"] < 0.95 * e["quiet"] and e["imm"] < 0.5 * e["loud"], e


def test_imm_switches_to_the_manoeuvre_model_under_sustained_acceleration() -> None:
    dt, sigma = 0.1, 0.02
    t = np.arange(0.0, 6.0, dt)
    accel = np.where((t >= 3.0) & (t < 5.0), -4.0, 0.0)
    for seed in range(3):
        _, z = _walk(accel, dt, seed, sigma)
        _, mu = _track_1d(two_model(0.2, 50.0, 2.0, 0.5, 0.05), t, z, sigma)
        straight = float(np.median(mu[(t > 1.0) & (t < 2.9)]))
        assert straight < 0.01  # straight: the quiet model
        # the manoeuvre raises the manoeuvre model's probability by more than an order of magnitude
        assert float(mu[(t > 3.2) & (t < 5.0)].mean()) > 20.0 * straight


def test_tracker_keeps_the_imm_bank_aligned_with_its_tracks() -> None:
    tr = Tracker(TrackParams(imm=True, max_coast=0.2))
    cov = np.eye(3)[None] * 0.01
    for k in range(30):
        t = k / 60
        p = np.array([[2.0 + 1.0 * t, 0.0, 0.9], [3.0, 2.0 - 1.0 * t, 0.9]])
        n = 2 if k < 15 else 1  # the second obstacle disappears: its track is deleted
        tr.step(t, p[:n], np.full((n, 3), 0.8), np.repeat(cov, n, 0), np.repeat(cov, n, 0))
        assert tr.imm is not None
        assert len(tr.imm) == len(tr)
        xb, Pb = tr.imm.output()
        np.testing.assert_allclose(xb, tr.x, atol=1e-9)
        np.testing.assert_allclose(Pb, tr.P, atol=1e-9)
    assert len(tr) == 1
    np.testing.assert_allclose(tr.x[0, 3:5], [1.0, 0.0], atol=0.15)
